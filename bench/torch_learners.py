#!/usr/bin/python3
"""PyTorch reference timings for the batchnav learners (CPU, float32).

Usage: python3 bench/torch_learners.py [--threads N[,M...]] [--seconds S] [--quick] [--json FILE] [--stock-malloc]

What is counted (everything inside the timed loop; setup is not):
  sgemm      1024x1024 @ 1024x1024 matmul -> "gflops" (checks which BLAS torch uses).
  ddpg       one gradient step, network mlp400-300, minibatch 64/100/256 -> "updates_per_s":
             torch.randint indices + LongTensor indexing of a 100000-transition replay
             (s, a, r, s', done as separate tensors), target y = r + gamma(1-d)Q'(s',mu'(s'))
             under no_grad, critic MSE + Adam(1e-3) step, actor loss -Q(s,mu(s)).mean() with
             the critic's parameters frozen (requires_grad_(False): no critic weight gradients,
             as batchnav computes none there) + Adam(1e-4) step, soft update (tau 0.005) of both
             targets via
             torch._foreach_mul_/_foreach_add_ (measured faster than a per-tensor loop).
  ppo        one full-batch epoch on 8000 samples -> "epoch_s" (seconds, lower is better):
             actor forward, diagonal-Gaussian log-prob in closed form (var 0.8 per dim: the same
             formula as batchnav's, rather than torch.distributions' general one), ratio,
             clipped surrogate (0.2) on precomputed normalised advantages, critic forward + MSE
             to precomputed returns, backward, separate actor/critic Adam(3e-4) steps.
  inference  actor mean-action forward under no_grad at batch 1 and 4096 -> "samples_per_s".
Adam uses foreach=True (faster than the default per-parameter loop in torch 1.13 on CPU);
zero_grad(set_to_none=True). Each row is measured at every thread count of --threads in turn
(1, 2, 1, 2, ...), 3 windows of about S seconds each after a warm-up, and reports the median of
its 3 windows ("windows" in the JSON). Per thread count N: OpenBLAS's own pool set to N
(torch.set_num_threads does not reach it with Debian's torch), torch's intra-op threads
(OpenMP, the elementwise ops) set by --intraop (default 1), set_num_interop_threads(1). On
this project's 2-core machine intra-op 1 is PyTorch's faster 2-thread configuration (DDPG
minibatch 100: 521 updates/s against 182 with intra-op 2; PPO MLP epoch 0.061 s against 0.121:
its OpenMP workers spin against OpenBLAS's); --intraop N gives the other. The JSON records the BLAS (every row), torch.__config__.show() and
threadpoolctl's view where it is installed; a torch that does not use OpenBLAS is refused (exit
status 3): batchnav's side uses OpenBLAS, and another BLAS would compare libraries, not learners.

Allocator: by default glibc malloc is told (mallopt) to keep freed memory instead of returning
it to the OS (mmap threshold 32 MiB, no trimming). Otherwise every large temporary tensor is
page-faulted in again on each step, which in this VM costs ~15 us per 4 KiB page and makes
PPO epochs ~3x slower; the C++ learners preallocate their workspaces, so the tuned setting is
the comparable one. --stock-malloc measures glibc's default behaviour (rows say "malloc").
"""
import argparse, ctypes, json, math, os, sys, tempfile, time

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--threads", default="1", help="thread counts, e.g. 1,2")
ap.add_argument("--seconds", type=float, default=None)
ap.add_argument("--quick", action="store_true")
ap.add_argument("--json", default=None)
ap.add_argument("--stock-malloc", action="store_true", help="leave glibc malloc at its defaults")
ap.add_argument("--intraop", default="1", help="torch's intra-op threads: 1, or N (the row's thread count)")
args = ap.parse_args()
MALLOC = "glibc-default"
if not args.stock_malloc:  # must happen before torch allocates anything
    libc = ctypes.CDLL("libc.so.6")
    if libc.mallopt(-3, 32 << 20) and libc.mallopt(-1, 1 << 30):  # M_MMAP_THRESHOLD, M_TRIM_THRESHOLD
        MALLOC = "tuned"
SECONDS = args.seconds if args.seconds is not None else (0.5 if args.quick else 2.0)
try:
    THREADS = [int(t) for t in args.threads.split(",")]
    if not THREADS or min(THREADS) < 1:
        raise ValueError
except ValueError:
    ap.error("--threads: expected positive thread counts separated by commas, e.g. 1,2; got %r" % args.threads)
N = max(THREADS)
if args.intraop not in ("1", "N"):
    ap.error("--intraop: 1 or N, got %r" % args.intraop)
os.environ["OPENBLAS_NUM_THREADS"] = str(N)  # read by OpenBLAS when torch loads it
os.environ["OMP_NUM_THREADS"] = str(N)

try:
    import torch
except ImportError:  # e.g. a pyenv `python3` first on PATH: Debian's torch lives in /usr/bin/python3
    if os.path.exists("/usr/bin/python3") and os.path.realpath(sys.executable) != os.path.realpath("/usr/bin/python3"):
        print("torch not importable from %s; re-running under /usr/bin/python3" % sys.executable, file=sys.stderr)
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    raise
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(N)
torch.set_num_interop_threads(1)
torch.manual_seed(0)
OPENBLAS = None  # the ctypes handle of the OpenBLAS torch loaded (blas_info)


def set_threads(n):
    torch.set_num_threads(n if args.intraop == "N" else 1)
    if OPENBLAS is not None:
        OPENBLAS.openblas_set_num_threads(n)


def blas_info():
    """Which BLAS library is mapped into this process, and OpenBLAS's config/threads if it is."""
    libs = sorted({l.split()[-1] for l in open("/proc/self/maps")
                   if "/" in l and any(k in l.split()[-1].lower() for k in ("blas", "mkl", "blis"))})
    ob = [p for p in libs if "libopenblas" in os.path.basename(p)]
    if not ob:
        return "NOT OpenBLAS: " + (", ".join(libs) or "no BLAS library mapped"), libs
    global OPENBLAS
    lib = OPENBLAS = ctypes.CDLL(ob[0])  # same handle torch loaded
    lib.openblas_set_num_threads(N)
    lib.openblas_get_config.restype = lib.openblas_get_corename.restype = ctypes.c_char_p
    return ("%s core=%s threads=%d (%s)" % (lib.openblas_get_config().decode(), lib.openblas_get_corename().decode(),
                                           lib.openblas_get_num_threads(), ob[0]), libs)


def warm_up(fn):
    t0 = time.perf_counter()
    for i in range(1000000):
        fn()
        if i >= 2 and time.perf_counter() - t0 > 0.25 * SECONDS:
            break


def window_rate(fn):
    """Calls per second of fn() over one window of ~SECONDS."""
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= SECONDS:
            return n / dt


def rates_by_threads(fn, threads=None):
    """{thread count: [3 windows' calls per second]}, the thread counts taken in turn."""
    threads = threads or THREADS
    for t in threads:
        set_threads(t)
        warm_up(fn)
    out = {t: [] for t in threads}
    for _ in range(3):
        for t in threads:
            set_threads(t)
            out[t].append(window_rate(fn))
    set_threads(N)
    return out


# ---------------------------------------------------------------- networks
def mlp(i, o):
    return nn.Sequential(nn.Linear(i, 400), nn.ReLU(), nn.Linear(400, 300), nn.ReLU(), nn.Linear(300, o))


def squash(o):  # action 0 in (0,1) (sigmoid), action 1 in (-1,1) (tanh)
    return torch.cat((torch.sigmoid(o[:, :1]), torch.tanh(o[:, 1:])), 1)


class MlpActor(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = mlp(16, 2)

    def forward(self, s):
        return squash(self.net(s))


class ResBlock(nn.Module):
    def __init__(self, d, h=512):
        super().__init__()
        self.l1, self.l2 = nn.Linear(d, h), nn.Linear(h, d)

    def forward(self, x):
        return F.leaky_relu(self.l2(F.leaky_relu(self.l1(x), 0.2)) + x, 0.2)


class ResTrunk(nn.Module):  # x0(16) -> rb1(16); cat[x0, rb1](32) -> rb2(32)
    def __init__(self):
        super().__init__()
        self.rb1, self.rb2 = ResBlock(16), ResBlock(32)

    def forward(self, x0):
        return self.rb2(torch.cat((x0, self.rb1(x0)), 1))


class ResActor(nn.Module):
    def __init__(self):
        super().__init__()
        self.trunk, self.h0, self.h1 = ResTrunk(), nn.Linear(32, 1), nn.Linear(32, 1)

    def forward(self, s):
        z = self.trunk(s)
        return torch.cat((torch.sigmoid(self.h0(z)), torch.tanh(self.h1(z))), 1)


class ResCritic(nn.Module):
    def __init__(self):
        super().__init__()
        self.trunk, self.v = ResTrunk(), nn.Linear(32, 1)

    def forward(self, s):
        return self.v(self.trunk(s))


def adam(m, lr):
    return torch.optim.Adam(m.parameters(), lr=lr, foreach=True)


# ---------------------------------------------------------------- measurements
def bench_sgemm():
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    return {t: [2 * 1024 ** 3 * r / 1e9 for r in w] for t, w in rates_by_threads(lambda: torch.mm(a, b)).items()}


def bench_ddpg(mb, R=100000, gamma=0.99, tau=0.005):
    actor, critic = MlpActor(), mlp(18, 1)
    actor_t, critic_t = MlpActor(), mlp(18, 1)
    actor_t.load_state_dict(actor.state_dict())
    critic_t.load_state_dict(critic.state_dict())
    a_opt, c_opt = adam(actor, 1e-4), adam(critic, 1e-3)
    src = list(actor.parameters()) + list(critic.parameters())
    dst = list(actor_t.parameters()) + list(critic_t.parameters())
    S, A, Rw = torch.randn(R, 16), torch.rand(R, 2) * 2 - 1, torch.randn(R, 1)
    S2, D = torch.randn(R, 16), (torch.rand(R, 1) < 0.01).float()

    def update():
        idx = torch.randint(0, R, (mb,))
        s, a, r, s2, d = S[idx], A[idx], Rw[idx], S2[idx], D[idx]
        with torch.no_grad():
            y = r + gamma * (1 - d) * critic_t(torch.cat((s2, actor_t(s2)), 1))
        c_loss = F.mse_loss(critic(torch.cat((s, a), 1)), y)
        c_opt.zero_grad(set_to_none=True)
        c_loss.backward()
        c_opt.step()
        for p in critic.parameters():  # frozen: d(Q)/d(a) only, no critic weight gradients
            p.requires_grad_(False)
        a_loss = -critic(torch.cat((s, actor(s)), 1)).mean()
        a_opt.zero_grad(set_to_none=True)
        a_loss.backward()
        a_opt.step()
        for p in critic.parameters():
            p.requires_grad_(True)
        with torch.no_grad():
            torch._foreach_mul_(dst, 1 - tau)
            torch._foreach_add_(dst, src, alpha=tau)

    return rates_by_threads(update)


def bench_ppo(network, n=8000, var=0.8, clip=0.2):
    actor, critic = (ResActor(), ResCritic()) if network == "residual" else (MlpActor(), mlp(16, 1))
    a_opt, c_opt = adam(actor, 3e-4), adam(critic, 3e-4)
    const = -0.5 * 2 * math.log(2 * math.pi * var)

    def logp(mean, act):  # the diagonal Gaussian in closed form, as batchnav's
        return const - 0.5 * ((act - mean) ** 2).sum(1) / var

    S = torch.randn(n, 16)
    with torch.no_grad():
        mean0 = actor(S)
        act = mean0 + math.sqrt(var) * torch.randn(n, 2)
        old_logp = logp(mean0, act)
    adv = torch.randn(n)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    ret = torch.randn(n)

    def epoch():
        ratio = torch.exp(logp(actor(S), act) - old_logp)
        a_loss = -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()
        c_loss = F.mse_loss(critic(S).squeeze(1), ret)
        a_opt.zero_grad(set_to_none=True)
        c_opt.zero_grad(set_to_none=True)
        a_loss.backward()
        c_loss.backward()
        a_opt.step()
        c_opt.step()

    return {t: [1.0 / r for r in w] for t, w in rates_by_threads(epoch).items()}


def bench_inference(network, batch):
    actor = ResActor() if network == "residual" else MlpActor()
    s = torch.randn(batch, 16)

    def fwd():
        with torch.no_grad():
            actor(s)

    return {t: [batch * r for r in w] for t, w in rates_by_threads(fwd).items()}


# ---------------------------------------------------------------- main
def threadpool_info():
    try:
        import threadpoolctl
    except ImportError:
        return "threadpoolctl not installed"
    return threadpoolctl.threadpool_info()


def median(v):
    v = sorted(v)
    return v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])


def main():
    blas, _ = blas_info()
    if blas.startswith("NOT OpenBLAS"):
        print("torch_learners: torch uses %s; batchnav's learners use OpenBLAS, so the comparison is "
              "refused (install Debian's python3-torch with libopenblas0: scripts/setup --with-torch)" % blas,
              file=sys.stderr)
        return 3
    ver = torch.__version__
    env = {k: os.environ.get(k, "-") for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}
    print("torch %s (%s), threads %s, interop=1, window=%.2fs, median of 3" % (
        ver, sys.executable, ",".join(map(str, THREADS)), SECONDS))
    print("BLAS: %s" % blas)
    print("env: OPENBLAS_CORETYPE=%(OPENBLAS_CORETYPE)s OPENBLAS_L2_SIZE=%(OPENBLAS_L2_SIZE)s" % env
          + "  malloc=" + MALLOC)
    base = {"impl": "pytorch", "torch_version": ver, "malloc": MALLOC, "blas": blas}
    rows = []
    for t, w in bench_sgemm().items():
        gf = median(w)
        print("sgemm 1024x1024, %d thread(s): %.1f GFLOP/s%s" % (
            t, gf, "" if gf > 30 else "  (slow: reference BLAS or throttled OpenBLAS?)"))
        rows.append(dict(base, algo="sgemm", network="1024x1024", minibatch=1024, threads=t, gflops=gf,
                         windows=w, torch_config=torch.__config__.show(), threadpool=threadpool_info()))
    plan = [("ddpg", "mlp400-300", mb) for mb in (64, 100, 256)]
    plan += [("ppo", net, 8000) for net in ("residual", "mlp400-300")]
    plan += [("inference", net, b) for net in ("residual", "mlp400-300") for b in (1, 4096)]
    print("%-10s %-16s %9s %7s  %s" % ("algo", "network", "minibatch", "threads", "result (median, range)"))
    for algo, net, mb in plan:
        if algo == "ddpg":
            key, by_t, txt = "updates_per_s", bench_ddpg(mb), "%.1f updates/s"
        elif algo == "ppo":
            key, by_t, txt = "epoch_s", bench_ppo(net), "%.4f s/epoch"
        else:
            key, by_t, txt = "samples_per_s", bench_inference(net, mb), "%.4g samples/s"
        for t, w in by_t.items():
            v = median(w)
            print("%-10s %-16s %9d %7d  %s [%.4g, %.4g]" % (algo, net, mb, t, txt % v, min(w), max(w)), flush=True)
            rows.append(dict(base, algo=algo, network=net, minibatch=mb, threads=t, windows=w,
                             openblas_threads=t, torch_intraop_threads=t if args.intraop == "N" else 1,
                             **{key: v}))
    if args.json:
        d = os.path.dirname(os.path.abspath(args.json))
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".torch_learners.", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(rows, f, indent=1)
        os.replace(tmp, args.json)
        print("wrote %s" % args.json)


if __name__ == "__main__":
    sys.exit(main())
