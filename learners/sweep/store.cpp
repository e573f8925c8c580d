#include "learners/sweep/store.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

namespace batchnav {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double now_s() {
  using namespace std::chrono;
  return duration<double>(system_clock::now().time_since_epoch()).count();
}

const char* kSchema = R"sql(
CREATE TABLE sweep(
  id INTEGER PRIMARY KEY CHECK (id = 1),
  spec_path TEXT NOT NULL, spec_text TEXT NOT NULL, spec_hash TEXT NOT NULL,
  frame_hash TEXT NOT NULL,
  metric TEXT NOT NULL, maximize INTEGER NOT NULL, tiebreak TEXT NOT NULL,
  tiebreak_maximize INTEGER NOT NULL, halving INTEGER NOT NULL, rung_budgets TEXT NOT NULL,
  params TEXT NOT NULL, log_params TEXT NOT NULL, seeds INTEGER NOT NULL, created REAL NOT NULL);
CREATE TABLE points(
  id INTEGER PRIMARY KEY, label TEXT NOT NULL UNIQUE, params TEXT NOT NULL,
  overrides TEXT NOT NULL);
CREATE TABLE trials(
  id INTEGER PRIMARY KEY, point INTEGER NOT NULL REFERENCES points(id), seed INTEGER NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'waiting', 'done', 'failed',
                                         'pruned')),
  rung INTEGER NOT NULL DEFAULT 0, env_steps INTEGER NOT NULL DEFAULT 0,
  wall_s REAL NOT NULL DEFAULT 0, worker TEXT, host TEXT, started REAL, ended REAL,
  folder TEXT NOT NULL, message TEXT, metric REAL, tiebreak REAL, UNIQUE (point, seed));
CREATE TABLE rungs(
  trial INTEGER NOT NULL REFERENCES trials(id), rung INTEGER NOT NULL,
  env_steps INTEGER NOT NULL, metric REAL, tiebreak REAL, decision TEXT NOT NULL,
  PRIMARY KEY (trial, rung));
CREATE TABLE metrics(
  trial INTEGER NOT NULL, env_steps INTEGER NOT NULL, name TEXT NOT NULL, value REAL,
  PRIMARY KEY (trial, env_steps, name)) WITHOUT ROWID;
CREATE TABLE evals(
  trial INTEGER NOT NULL, rung INTEGER NOT NULL, env_steps INTEGER NOT NULL, name TEXT NOT NULL,
  value REAL, PRIMARY KEY (trial, rung, name)) WITHOUT ROWID;
)sql";

// One prepared statement; binds by position from 1.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql, const std::string& file) : db_(db), file_(file) {
    if (sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) != SQLITE_OK) fail("prepare");
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt& bind(int i, int64_t v) { return check(sqlite3_bind_int64(s_, i, v)); }
  Stmt& bind(int i, int v) { return bind(i, int64_t(v)); }
  Stmt& bind(int i, double v) {
    return check(std::isfinite(v) ? sqlite3_bind_double(s_, i, v) : sqlite3_bind_null(s_, i));
  }
  Stmt& bind(int i, const std::string& v) {
    return check(sqlite3_bind_text(s_, i, v.data(), int(v.size()), SQLITE_TRANSIENT));
  }
  bool row() {  // steps; true while a row is there
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc != SQLITE_DONE) fail("step");
    return false;
  }
  void run() {
    row();
    sqlite3_reset(s_);
  }
  void reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  int64_t i64(int c) const { return sqlite3_column_int64(s_, c); }
  double dbl(int c) const {
    return sqlite3_column_type(s_, c) == SQLITE_NULL ? kNaN : sqlite3_column_double(s_, c);
  }
  std::string text(int c) const {
    const auto* p = sqlite3_column_text(s_, c);
    return p ? std::string(reinterpret_cast<const char*>(p)) : std::string();
  }

 private:
  Stmt& check(int rc) {
    if (rc != SQLITE_OK) fail("bind");
    return *this;
  }
  [[noreturn]] void fail(const char* what) const {
    throw StoreError(file_ + ": SQLite " + what + ": " + sqlite3_errmsg(db_));
  }
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
  const std::string& file_;
};

// BEGIN IMMEDIATE ... COMMIT, rolled back if the scope ends by an exception.
class Tx {
 public:
  Tx(sqlite3* db, const std::string& file) : db_(db), file_(file) { exec("BEGIN IMMEDIATE"); }
  ~Tx() {
    if (!done_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  void commit() {
    exec("COMMIT");
    done_ = true;
  }

 private:
  void exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      std::string m = err ? err : "error";
      sqlite3_free(err);
      throw StoreError(file_ + ": SQLite " + sql + ": " + m);
    }
  }
  sqlite3* db_;
  const std::string& file_;
  bool done_ = false;
};

const char* kTrialColumns =
    "t.id, t.point, t.seed, t.status, t.rung, t.env_steps, t.wall_s, t.started, t.ended, "
    "t.worker, t.host, t.folder, t.message, t.metric, t.tiebreak, p.label, p.params, p.overrides "
    "FROM trials t JOIN points p ON p.id = t.point";

TrialRow read_trial(const Stmt& s) {
  TrialRow t;
  t.id = s.i64(0), t.point = s.i64(1), t.seed = s.i64(2);
  t.status = s.text(3);
  t.rung = int(s.i64(4));
  t.env_steps = s.i64(5);
  t.wall_s = s.dbl(6), t.started = s.dbl(7), t.ended = s.dbl(8);
  t.worker = s.text(9), t.host = s.text(10), t.folder = s.text(11), t.message = s.text(12);
  t.metric = s.dbl(13), t.tiebreak = s.dbl(14);
  t.label = s.text(15), t.params = s.text(16);
  for (const auto& o : nlohmann::json::parse(s.text(17)))
    t.overrides.push_back(o.get<std::string>());
  return t;
}

}  // namespace

SweepStore::SweepStore(const std::string& file, bool create, bool readonly)
    : file_(file), readonly_(readonly) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const bool exists = fs::exists(file, ec);
  if (!exists && !create) throw StoreError(file + ": no sweep store here (not a sweep folder?)");
  const int flags =
      readonly ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0);
  if (sqlite3_open_v2(file.c_str(), &db_, flags | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
    const std::string m = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw StoreError(file + ": cannot open the sweep store: " + m);
  }
  sqlite3_busy_timeout(db_, 30000);
  try {
    check_identity(!exists);
  } catch (...) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

SweepStore::~SweepStore() {
  if (db_) sqlite3_close(db_);
}

void SweepStore::exec(const char* sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string m = err ? err : sqlite3_errmsg(db_);
    sqlite3_free(err);
    throw StoreError(file_ + ": " + m);
  }
}

void SweepStore::check_identity(bool fresh) {
  auto pragma = [&](const char* sql) {
    Stmt s(db_, sql, file_);
    return s.row() ? s.i64(0) : int64_t(0);
  };
  int64_t app = 0, version = 0, tables = 0;
  try {
    app = pragma("PRAGMA application_id");
    version = pragma("PRAGMA user_version");
    tables = pragma("SELECT count(*) FROM sqlite_master");
  } catch (const StoreError& e) {
    throw StoreError(file_ +
                     ": not a readable SQLite file (corrupted, or not a sweep store): " + e.what());
  }
  if (fresh || (app == 0 && version == 0 && tables == 0)) {
    if (readonly_)  // an empty file: a sweep killed as it created its store
      throw StoreError(file_ + ": the sweep store holds no sweep yet");
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=FULL");
    Tx tx(db_, file_);
    exec(kSchema);
    exec(("PRAGMA application_id=" + std::to_string(kApplicationId)).c_str());
    exec(("PRAGMA user_version=" + std::to_string(kSchemaVersion)).c_str());
    tx.commit();
    return;
  }
  if (app != kApplicationId)
    throw StoreError(file_ +
                     ": an SQLite file that is not a batchnav sweep store (application_id " +
                     std::to_string(app) + "); use another --out");
  if (version != kSchemaVersion)
    throw StoreError(file_ + ": a sweep store of schema version " + std::to_string(version) +
                     "; this batchnav reads version " + std::to_string(kSchemaVersion));
  Stmt q(db_, "PRAGMA quick_check", file_);
  if (!q.row() || q.text(0) != "ok")
    throw StoreError(file_ + ": the sweep store is corrupted (quick_check: " + q.text(0) + ")");
  if (!readonly_) exec("PRAGMA synchronous=FULL");
}

std::optional<SweepRow> SweepStore::sweep() const {
  Stmt s(db_,
         "SELECT spec_path, spec_text, spec_hash, metric, maximize, tiebreak, tiebreak_maximize, "
         "halving, rung_budgets, params, seeds, created, log_params, frame_hash FROM sweep WHERE "
         "id = 1",
         file_);
  if (!s.row()) return std::nullopt;
  SweepRow r;
  r.spec_path = s.text(0), r.spec_text = s.text(1), r.spec_hash = s.text(2), r.metric = s.text(3);
  r.maximize = s.i64(4) != 0;
  r.tiebreak = s.text(5);
  r.tiebreak_maximize = s.i64(6) != 0;
  r.halving = s.i64(7) != 0;
  r.rung_budgets = nlohmann::json::parse(s.text(8)).get<std::vector<int64_t>>();
  r.params = nlohmann::json::parse(s.text(9)).get<std::vector<std::string>>();
  r.seeds = s.i64(10);
  r.created = s.dbl(11);
  r.log_params = nlohmann::json::parse(s.text(12)).get<std::vector<std::string>>();
  r.frame_hash = s.text(13);
  return r;
}

namespace {
int insert_points(sqlite3* db, const std::string& file, const SweepSpec& spec,
                  const std::vector<SweepPoint>& points) {
  Stmt find(db, "SELECT id FROM points WHERE label = ?1", file);
  Stmt addp(db, "INSERT INTO points(label, params, overrides) VALUES (?1, ?2, ?3)", file);
  Stmt addt(db, "INSERT INTO trials(point, seed, status, folder) VALUES (?1, ?2, 'queued', '')",
            file);
  Stmt folder(db, "UPDATE trials SET folder = 'trials/' || id WHERE folder = ''", file);
  int added = 0;
  for (const SweepPoint& p : points) {
    find.reset();
    find.bind(1, p.label());
    if (find.row()) continue;
    nlohmann::json ov = nlohmann::json::array();
    for (const auto& [k, v] : p.values) ov.push_back(k + "=" + v);
    addp.reset();
    addp.bind(1, p.label()).bind(2, p.json()).bind(3, ov.dump()).run();
    const int64_t id = sqlite3_last_insert_rowid(db);
    for (int64_t seed : spec.seeds) {
      addt.reset();
      addt.bind(1, id).bind(2, seed).run();
    }
    ++added;
  }
  folder.run();
  return added;
}
}  // namespace

void SweepStore::init(const SweepSpec& spec, const std::vector<SweepPoint>& points) {
  Tx tx(db_, file_);
  nlohmann::json keys = nlohmann::json::array(), logs = nlohmann::json::array();
  for (const auto& p : spec.params) {
    keys.push_back(p.key);
    if (p.log) logs.push_back(p.key);
  }
  Stmt s(
      db_,
      "INSERT INTO sweep(id, spec_path, spec_text, spec_hash, metric, maximize, tiebreak, "
      "tiebreak_maximize, halving, rung_budgets, params, seeds, created, log_params, frame_hash) "
      "VALUES (1, ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
      file_);
  s.bind(1, spec.path).bind(2, spec.text).bind(3, spec.hash).bind(4, spec.metric);
  s.bind(5, int(spec.maximize)).bind(6, spec.tiebreak).bind(7, int(spec.tiebreak_maximize));
  s.bind(8, int(spec.halving)).bind(9, nlohmann::json(spec.rung_budgets()).dump());
  s.bind(10, keys.dump()).bind(11, int64_t(spec.seeds.size())).bind(12, now_s());
  s.bind(13, logs.dump()).bind(14, spec.frame_hash);
  s.run();
  insert_points(db_, file_, spec, points);
  tx.commit();
}

int SweepStore::extend(const SweepSpec& spec, const std::vector<SweepPoint>& points) {
  Tx tx(db_, file_);
  const int added = insert_points(db_, file_, spec, points);
  Stmt s(db_, "UPDATE sweep SET spec_path = ?1, spec_text = ?2, spec_hash = ?3 WHERE id = 1",
         file_);
  s.bind(1, spec.path).bind(2, spec.text).bind(3, spec.hash).run();
  tx.commit();
  return added;
}

int SweepStore::requeue_running() {
  Tx tx(db_, file_);
  exec("UPDATE trials SET status = 'queued' WHERE status = 'running'");
  const int n = sqlite3_changes(db_);
  tx.commit();
  return n;
}

int SweepStore::requeue_failed() {
  Tx tx(db_, file_);
  exec("UPDATE trials SET status = 'queued', ended = NULL WHERE status = 'failed'");
  const int n = sqlite3_changes(db_);
  tx.commit();
  return n;
}

std::optional<TrialRow> SweepStore::claim(const std::string& worker, const std::string& host) {
  Tx tx(db_, file_);
  Stmt s(db_,
         (std::string("SELECT ") + kTrialColumns + " WHERE t.status = 'queued' ORDER BY t.rung " +
          (highest_first_ ? "DESC" : "ASC") + ", t.id LIMIT 1")
             .c_str(),
         file_);
  if (!s.row()) return std::nullopt;
  TrialRow t = read_trial(s);
  Stmt u(db_,
         "UPDATE trials SET status = 'running', worker = ?2, host = ?3, "
         "started = coalesce(started, ?4) WHERE id = ?1",
         file_);
  u.bind(1, t.id).bind(2, worker).bind(3, host).bind(4, now_s()).run();
  tx.commit();
  t.status = "running", t.worker = worker, t.host = host;
  return t;
}

void SweepStore::requeue(int64_t trial, double wall_s) {
  Tx tx(db_, file_);
  Stmt u(db_, "UPDATE trials SET status = 'queued', wall_s = wall_s + ?2 WHERE id = ?1", file_);
  u.bind(1, trial).bind(2, wall_s).run();
  tx.commit();
}

void SweepStore::fail(int64_t trial, const std::string& message, double wall_s) {
  Tx tx(db_, file_);
  Stmt u(db_,
         "UPDATE trials SET status = 'failed', message = ?2, wall_s = wall_s + ?3, ended = ?4 "
         "WHERE id = ?1",
         file_);
  u.bind(1, trial).bind(2, message).bind(3, wall_s).bind(4, now_s()).run();
  tx.commit();
}

void SweepStore::finish_rung(int64_t trial, int rung, int64_t env_steps, double metric,
                             double tiebreak, const Fields& eval, bool last, double wall_s) {
  Tx tx(db_, file_);
  Stmt r(db_,
         "INSERT OR REPLACE INTO rungs(trial, rung, env_steps, metric, tiebreak, decision) "
         "VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
         file_);
  r.bind(1, trial).bind(2, rung).bind(3, env_steps).bind(4, metric).bind(5, tiebreak);
  r.bind(6, std::string(last ? "final" : "pending")).run();
  Stmt e(db_,
         "INSERT OR REPLACE INTO evals(trial, rung, env_steps, name, value) "
         "VALUES (?1, ?2, ?3, ?4, ?5)",
         file_);
  for (const auto& [name, value] : eval) {
    e.reset();
    e.bind(1, trial).bind(2, rung).bind(3, env_steps).bind(4, name).bind(5, value).run();
  }
  Stmt u(db_,
         "UPDATE trials SET status = ?2, env_steps = ?3, metric = ?4, tiebreak = ?5, "
         "wall_s = wall_s + ?6, ended = CASE WHEN ?2 IN ('done', 'pruned') THEN ?7 ELSE ended "
         "END, rung = rung + (?2 = 'queued'), message = NULL WHERE id = ?1",
         file_);
  // A trial that finishes a rung its point was already decided at (one run again with
  // --retry-failed) follows its point: on, or pruned.
  std::string status = last ? "done" : "waiting";
  if (!last) {
    Stmt d(db_,
           "SELECT r.decision FROM rungs r JOIN trials t ON t.id = r.trial WHERE t.point = "
           "(SELECT point FROM trials WHERE id = ?1) AND r.rung = ?2 AND r.decision IN "
           "('promoted', 'pruned') LIMIT 1",
           file_);
    d.bind(1, trial).bind(2, rung);
    if (d.row()) {
      const std::string decision = d.text(0);
      status = decision == "promoted" ? "queued" : "pruned";
      Stmt set(db_, "UPDATE rungs SET decision = ?3 WHERE trial = ?1 AND rung = ?2", file_);
      set.bind(1, trial).bind(2, rung).bind(3, decision).run();
    }
  }
  u.bind(1, trial).bind(2, status).bind(3, env_steps);
  u.bind(4, metric).bind(5, tiebreak).bind(6, wall_s).bind(7, now_s()).run();
  tx.commit();
}

namespace {
struct RankedPoint {
  int64_t point;
  double metric, tiebreak;
  int64_t waiting;
};
void sort_points(std::vector<RankedPoint>& pts, bool maximize, bool tiebreak_maximize) {
  auto better = [&](const RankedPoint& a, const RankedPoint& b) {
    const bool fa = std::isfinite(a.metric), fb = std::isfinite(b.metric);
    if (fa != fb) return fa;
    if (fa && a.metric != b.metric) return maximize ? a.metric > b.metric : a.metric < b.metric;
    const bool ta = std::isfinite(a.tiebreak), tb = std::isfinite(b.tiebreak);
    if (ta != tb) return ta;
    if (ta && a.tiebreak != b.tiebreak)
      return tiebreak_maximize ? a.tiebreak > b.tiebreak : a.tiebreak < b.tiebreak;
    return a.point < b.point;
  };
  std::sort(pts.begin(), pts.end(), better);
}
}  // namespace

bool SweepStore::promote_async(double eta, bool maximize, bool tiebreak_maximize) {
  Tx tx(db_, file_);
  Stmt top(db_, "SELECT max(rung) FROM rungs", file_);
  if (!top.row() || !std::isfinite(top.dbl(0))) return false;
  bool any = false;
  // The points that finished rung r with every seed that did not fail.
  Stmt m(db_,
         "SELECT t.point, avg(r.metric), avg(r.tiebreak), "
         "sum(t.status = 'waiting' AND t.rung = ?1), count(r.metric) FROM trials t "
         "JOIN rungs r ON r.trial = t.id AND r.rung = ?1 GROUP BY t.point HAVING count(*) = "
         "(SELECT count(*) FROM trials u WHERE u.point = t.point AND u.status != 'failed') "
         "ORDER BY t.point",
         file_);
  Stmt up(db_,
          "UPDATE trials SET status = 'queued', rung = rung + 1 WHERE point = ?1 AND "
          "status = 'waiting' AND rung = ?2",
          file_);
  Stmt dec(db_,
           "UPDATE rungs SET decision = 'promoted' WHERE rung = ?2 AND trial IN "
           "(SELECT id FROM trials WHERE point = ?1)",
           file_);
  for (int rung = int(top.i64(0)); rung >= 0; --rung) {
    std::vector<RankedPoint> pts;
    m.reset();
    m.bind(1, rung);
    while (m.row()) pts.push_back({m.i64(0), m.i64(4) > 0 ? m.dbl(1) : kNaN, m.dbl(2), m.i64(3)});
    sort_points(pts, maximize, tiebreak_maximize);
    const size_t keep = size_t(std::floor(double(pts.size()) / eta + 1e-9));
    for (size_t i = 0; i < keep && i < pts.size(); ++i) {
      if (pts[i].waiting == 0 || !std::isfinite(pts[i].metric)) continue;
      up.reset();
      up.bind(1, pts[i].point).bind(2, rung).run();
      dec.reset();
      dec.bind(1, pts[i].point).bind(2, rung).run();
      any = true;
    }
  }
  tx.commit();
  return any;
}

int SweepStore::prune_waiting() {
  Tx tx(db_, file_);
  exec(
      "UPDATE rungs SET decision = 'pruned' WHERE decision = 'pending' AND trial IN "
      "(SELECT id FROM trials WHERE status = 'waiting')");
  Stmt u(db_, "UPDATE trials SET status = 'pruned', ended = ?1 WHERE status = 'waiting'", file_);
  u.bind(1, now_s()).run();
  const int n = sqlite3_changes(db_);
  tx.commit();
  return n;
}

bool SweepStore::decide_rung(double eta, bool maximize, bool tiebreak_maximize) {
  Tx tx(db_, file_);
  {
    Stmt busy(db_, "SELECT count(*) FROM trials WHERE status IN ('queued', 'running')", file_);
    if (busy.row() && busy.i64(0) > 0) return false;
  }
  Stmt low(db_, "SELECT min(rung) FROM trials WHERE status = 'waiting'", file_);
  if (!low.row() || !std::isfinite(low.dbl(0))) return false;
  const int rung = int(low.i64(0));
  // Each point's mean metric and tiebreak over its seeds' trials that finished this rung.
  std::vector<RankedPoint> pts;
  Stmt m(db_,
         "SELECT t.point, avg(r.metric), avg(r.tiebreak), count(r.metric) FROM trials t "
         "JOIN rungs r ON r.trial = t.id AND r.rung = ?1 WHERE t.status = 'waiting' "
         "AND t.rung = ?1 GROUP BY t.point ORDER BY t.point",
         file_);
  m.bind(1, rung);
  while (m.row()) pts.push_back({m.i64(0), m.i64(3) > 0 ? m.dbl(1) : kNaN, m.dbl(2), 0});
  sort_points(pts, maximize, tiebreak_maximize);
  const size_t keep = std::max<size_t>(1, size_t(std::floor(double(pts.size()) / eta + 1e-9)));
  Stmt up(db_,
          "UPDATE trials SET status = CASE WHEN ?2 THEN 'queued' ELSE 'pruned' END, "
          "rung = CASE WHEN ?2 THEN rung + 1 ELSE rung END, "
          "ended = CASE WHEN ?2 THEN ended ELSE ?4 END "
          "WHERE point = ?1 AND status = 'waiting' AND rung = ?3",
          file_);
  Stmt dec(db_,
           "UPDATE rungs SET decision = ?2 WHERE rung = ?3 AND decision = 'pending' AND trial IN "
           "(SELECT id FROM trials WHERE point = ?1 AND status = 'waiting')",
           file_);
  const double t = now_s();
  for (size_t i = 0; i < pts.size(); ++i) {
    const bool promote = i < keep && std::isfinite(pts[i].metric);
    dec.reset();
    dec.bind(1, pts[i].point)
        .bind(2, std::string(promote ? "promoted" : "pruned"))
        .bind(3, rung)
        .run();
    up.reset();
    up.bind(1, pts[i].point).bind(2, int(promote)).bind(3, rung).bind(4, t).run();
  }
  tx.commit();
  return true;
}

void SweepStore::record(int64_t trial, int64_t env_steps, const Fields& fields) {
  Tx tx(db_, file_);
  Stmt s(db_,
         "INSERT OR REPLACE INTO metrics(trial, env_steps, name, value) VALUES (?1, ?2, ?3, ?4)",
         file_);
  for (const auto& [name, value] : fields) {
    s.reset();
    s.bind(1, trial).bind(2, env_steps).bind(3, name).bind(4, value).run();
  }
  Stmt u(db_, "UPDATE trials SET env_steps = max(env_steps, ?2) WHERE id = ?1", file_);
  u.bind(1, trial).bind(2, env_steps).run();
  tx.commit();
}

void SweepStore::cut(int64_t trial, int64_t env_steps) {
  Tx tx(db_, file_);
  Stmt s(db_, "DELETE FROM metrics WHERE trial = ?1 AND env_steps > ?2", file_);
  s.bind(1, trial).bind(2, env_steps).run();
  Stmt u(db_, "UPDATE trials SET env_steps = ?2 WHERE id = ?1", file_);
  u.bind(1, trial).bind(2, env_steps).run();
  tx.commit();
}

double SweepStore::last_value(int64_t trial, const std::string& name, int64_t env_steps) const {
  Stmt s(db_,
         "SELECT value FROM metrics WHERE trial = ?1 AND name = ?2 AND env_steps <= ?3 AND "
         "value IS NOT NULL ORDER BY env_steps DESC LIMIT 1",
         file_);
  s.bind(1, trial).bind(2, name).bind(3, env_steps);
  return s.row() ? s.dbl(0) : kNaN;
}

std::vector<TrialRow> SweepStore::trials() const {
  Stmt s(db_, (std::string("SELECT ") + kTrialColumns + " ORDER BY t.id").c_str(), file_);
  std::vector<TrialRow> out;
  while (s.row()) out.push_back(read_trial(s));
  return out;
}

std::vector<RungRow> SweepStore::rungs() const {
  Stmt s(db_,
         "SELECT r.trial, t.point, r.rung, r.env_steps, r.metric, r.tiebreak, r.decision FROM "
         "rungs r JOIN trials t ON t.id = r.trial ORDER BY r.trial, r.rung",
         file_);
  std::vector<RungRow> out;
  while (s.row())
    out.push_back({s.i64(0), s.i64(1), int(s.i64(2)), s.i64(3), s.dbl(4), s.dbl(5), s.text(6)});
  return out;
}

std::vector<SweepStore::MetricRow> SweepStore::metrics() const {
  Stmt s(db_, "SELECT trial, env_steps, name, value FROM metrics ORDER BY trial, env_steps, name",
         file_);
  std::vector<MetricRow> out;
  while (s.row()) out.push_back({s.i64(0), s.i64(1), s.text(2), s.dbl(3)});
  return out;
}

std::map<std::string, int> SweepStore::counts() const {
  std::map<std::string, int> out;
  for (const char* k : {"queued", "running", "waiting", "done", "failed", "pruned"}) out[k] = 0;
  Stmt s(db_, "SELECT status, count(*) FROM trials GROUP BY status", file_);
  while (s.row()) out[s.text(0)] = int(s.i64(1));
  return out;
}

}  // namespace batchnav
