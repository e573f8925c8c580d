"""scripts/segment_stats.py on a hand-made episodes.csv: the arrival share, the median length
and return of the arrivals and the median reward per step over the last N segments."""
import os
import subprocess
import sys

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "..", "scripts", "segment_stats.py")
HEADER = "episode,env_steps,instance,length,return,avg_reward_per_step,outcome,stage,episode_end\n"


def test_segment_stats_by_hand(tmp_path):
    rows = [  # length, return, reward/step, outcome
        (500, -100.0, -0.2, "collision"),  # dropped by --last 4
        (100, 1900.0, 19.0, "arrival"),
        (90, 1890.0, 21.0, "arrival"),
        (800, 40.0, 0.05, "timeout"),
        (80, 1920.0, 24.0, "arrival"),
    ]
    f = tmp_path / "episodes.csv"
    f.write_text(HEADER + "".join(f"{k},{k * 10},0,{l},{r},{s},{o},0,1\n"
                                  for k, (l, r, s, o) in enumerate(rows)))
    out = subprocess.run([sys.executable, SCRIPT, "--last", "4", str(f)], check=True,
                         capture_output=True, text=True).stdout
    row = [line for line in out.splitlines() if line.startswith(f"| {f}")][0]
    cells = [c.strip() for c in row.strip("|").split("|")]
    # 4 segments, 3 arrived; arrivals' lengths 100, 90, 80 -> 90; returns -> 1900;
    # reward/step of all four: 19, 21, 0.05, 24 -> (19 + 21) / 2 = 20.
    assert cells[1:] == ["4", "0.750", "90", "1900", "20"], cells
