#include "store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <openssl/evp.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

namespace varimesh::server {
namespace fs = std::filesystem;
using nlohmann::json;

std::string sha256_hex(std::string_view bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(bytes.data(), bytes.size(), digest, &length, EVP_sha256(), nullptr);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned i = 0; i < length; ++i) {
    out += hex[digest[i] >> 4];
    out += hex[digest[i] & 15];
  }
  return out;
}

namespace {

void write_all_and_sync(const fs::path& path, std::string_view bytes) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot create " + path.string());
  size_t done = 0;
  while (done < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      throw std::runtime_error("cannot write " + path.string());
    }
    done += size_t(n);
  }
  int synced = ::fsync(fd);
  int closed = ::close(fd);
  if (synced != 0 || closed != 0) throw std::runtime_error("cannot sync " + path.string());
}

void sync_directory(const fs::path& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

std::string unique_suffix() {
  static std::atomic<unsigned long> counter{0};
  return std::to_string(::getpid()) + "." + std::to_string(counter++);
}

}  // namespace

BlobStore::BlobStore(fs::path root) : root_(std::move(root)) {
  fs::create_directories(root_ / "tmp");
  // Leftovers of writes interrupted by a crash.
  for (const auto& entry : fs::directory_iterator(root_ / "tmp")) fs::remove(entry.path());
}

fs::path BlobStore::path_of(const std::string& sha) const { return root_ / sha.substr(0, 2) / sha; }

std::string BlobStore::put(std::string_view bytes) { return put(bytes, sha256_hex(bytes)); }

std::string BlobStore::put(std::string_view bytes, const std::string& sha) {
  fs::path target = path_of(sha);
  if (fs::exists(target)) return sha;
  if (fs::create_directories(target.parent_path())) sync_directory(root_);  // the new shard must survive too
  fs::path temp = root_ / "tmp" / (sha + "." + unique_suffix());
  try {
    write_all_and_sync(temp, bytes);
    fs::rename(temp, target);
  } catch (...) {
    std::error_code ignored;
    fs::remove(temp, ignored);
    throw;
  }
  sync_directory(target.parent_path());
  return sha;
}

bool BlobStore::contains(const std::string& sha) const { return fs::exists(path_of(sha)); }

std::optional<std::string> BlobStore::get(const std::string& sha) const {
  std::ifstream in(path_of(sha), std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream out;
  out << in.rdbuf();
  return std::move(out).str();
}

// ---------------------------------------------------------------------------

namespace {

class Statement {
 public:
  Statement(sqlite3* db, const char* sql) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK)
      throw std::runtime_error(std::string("sqlite prepare: ") + sqlite3_errmsg(db));
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement& bind(int i, const std::string& v) {
    sqlite3_bind_text(stmt_, i, v.data(), int(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& bind(int i, std::int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  Statement& bind(int i, double v) {
    sqlite3_bind_double(stmt_, i, v);
    return *this;
  }
  bool step() {
    int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw std::runtime_error(std::string("sqlite step: ") + sqlite3_errmsg(sqlite3_db_handle(stmt_)));
  }
  std::string text(int i) const {
    auto p = sqlite3_column_text(stmt_, i);
    return p ? std::string(reinterpret_cast<const char*>(p), size_t(sqlite3_column_bytes(stmt_, i))) : "";
  }
  std::int64_t integer(int i) const { return sqlite3_column_int64(stmt_, i); }
  double real(int i) const { return sqlite3_column_double(stmt_, i); }

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

json artifacts_to_json(const std::vector<ArtifactRecord>& artifacts) {
  json out = json::array();
  for (const auto& a : artifacts)
    out.push_back({{"name", a.name}, {"geometry", a.geometry}, {"storage_format", a.storage_format},
                   {"sha256", a.sha256}, {"size", a.size}, {"polygons", a.polygons}});
  return out;
}

std::vector<ArtifactRecord> artifacts_from_json(const json& j) {
  std::vector<ArtifactRecord> out;
  for (const auto& a : j)
    out.push_back({a.at("name"), a.at("geometry"), a.at("storage_format"), a.at("sha256"), a.at("size"),
                   a.value("polygons", false)});
  return out;
}

constexpr const char* job_columns =
    "id, seq, owner, kind, input_id, params, state, stage, fraction, figures, history, stage_seconds, "
    "statistics, error, artifacts, created, started, finished, attempts, cancel_requested, request_id";

JobRecord job_from_row(const Statement& s) {
  JobRecord j;
  j.id = s.text(0);
  j.seq = s.integer(1);
  j.owner = s.text(2);
  j.kind = s.text(3);
  j.input_id = s.text(4);
  j.params = json::parse(s.text(5));
  j.state = s.text(6);
  j.stage = s.text(7);
  j.fraction = s.real(8);
  j.figures = json::parse(s.text(9));
  j.history = json::parse(s.text(10));
  j.stage_seconds = json::parse(s.text(11));
  j.statistics = json::parse(s.text(12));
  j.error = json::parse(s.text(13));
  j.artifacts = artifacts_from_json(json::parse(s.text(14)));
  j.created = s.real(15);
  j.started = s.real(16);
  j.finished = s.real(17);
  j.attempts = int(s.integer(18));
  j.cancel_requested = s.integer(19) != 0;
  j.request_id = s.text(20);
  return j;
}

}  // namespace

namespace {
// Held for the daemon's lifetime: a second daemon on the same directory would
// delete the first one's temporary files and re-run its jobs.
int lock_data_dir(const fs::path& data_dir) {
  fs::create_directories(data_dir);
  fs::path path = data_dir / "lock";
  int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot open " + path.string());
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    throw std::runtime_error("the data directory " + data_dir.string() + " is in use by another varimeshd");
  }
  return fd;
}
}  // namespace

Store::Store(const fs::path& data_dir) : lock_fd_(lock_data_dir(data_dir)), blobs_(data_dir / "blobs") {
  fs::path db_path = data_dir / "varimesh.sqlite";
  if (sqlite3_open_v2(db_path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK)
    throw std::runtime_error("cannot open " + db_path.string());
  sqlite3_busy_timeout(db_, 5000);
  exec("PRAGMA journal_mode=WAL");
  exec("PRAGMA synchronous=FULL");
  exec("CREATE TABLE IF NOT EXISTS inputs (id TEXT PRIMARY KEY, owner TEXT NOT NULL, sha256 TEXT NOT NULL, "
       "size INTEGER NOT NULL, format TEXT NOT NULL, geometry TEXT NOT NULL, vertices INTEGER NOT NULL, "
       "faces INTEGER NOT NULL, created REAL NOT NULL)");
  exec("CREATE TABLE IF NOT EXISTS jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT UNIQUE NOT NULL, "
       "owner TEXT NOT NULL, kind TEXT NOT NULL, input_id TEXT NOT NULL, params TEXT NOT NULL, "
       "state TEXT NOT NULL, stage TEXT NOT NULL, fraction REAL NOT NULL, figures TEXT NOT NULL, "
       "history TEXT NOT NULL, stage_seconds TEXT NOT NULL, statistics TEXT NOT NULL, error TEXT NOT NULL, "
       "artifacts TEXT NOT NULL, created REAL NOT NULL, started REAL NOT NULL, finished REAL NOT NULL, "
       "attempts INTEGER NOT NULL, cancel_requested INTEGER NOT NULL, request_id TEXT NOT NULL)");
  exec("CREATE INDEX IF NOT EXISTS jobs_by_owner ON jobs(owner, seq)");
  exec("CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs(state, seq)");
}

Store::~Store() {
  sqlite3_close(db_);
  ::close(lock_fd_);
}

void Store::exec(const char* sql) const {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &error) != SQLITE_OK) {
    std::string message = error ? error : "unknown";
    sqlite3_free(error);
    throw std::runtime_error("sqlite: " + message + " in " + sql);
  }
}

void Store::insert_input(const InputRecord& r) {
  std::lock_guard lock(mutex_);
  Statement s(db_, "INSERT INTO inputs VALUES (?,?,?,?,?,?,?,?,?)");
  s.bind(1, r.id).bind(2, r.owner).bind(3, r.sha256).bind(4, r.size).bind(5, r.format).bind(6, r.geometry)
      .bind(7, r.vertices).bind(8, r.faces).bind(9, r.created);
  s.step();
}

std::optional<InputRecord> Store::find_input(const std::string& id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT id, owner, sha256, size, format, geometry, vertices, faces, created FROM inputs WHERE id=?");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return InputRecord{s.text(0), s.text(1), s.text(2), s.text(4), s.text(5),
                     s.integer(3), s.integer(6), s.integer(7), s.real(8)};
}

void Store::insert_job(JobRecord& j) {
  std::lock_guard lock(mutex_);
  Statement s(db_,
              "INSERT INTO jobs (id, owner, kind, input_id, params, state, stage, fraction, figures, history, "
              "stage_seconds, statistics, error, artifacts, created, started, finished, attempts, cancel_requested, "
              "request_id) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
  s.bind(1, j.id).bind(2, j.owner).bind(3, j.kind).bind(4, j.input_id).bind(5, j.params.dump(-1, ' ', false, json::error_handler_t::replace))
      .bind(6, j.state).bind(7, j.stage).bind(8, j.fraction).bind(9, j.figures.dump(-1, ' ', false, json::error_handler_t::replace)).bind(10, j.history.dump(-1, ' ', false, json::error_handler_t::replace))
      .bind(11, j.stage_seconds.dump(-1, ' ', false, json::error_handler_t::replace)).bind(12, j.statistics.dump(-1, ' ', false, json::error_handler_t::replace)).bind(13, j.error.dump(-1, ' ', false, json::error_handler_t::replace))
      .bind(14, artifacts_to_json(j.artifacts).dump(-1, ' ', false, json::error_handler_t::replace)).bind(15, j.created).bind(16, j.started)
      .bind(17, j.finished).bind(18, std::int64_t(j.attempts)).bind(19, std::int64_t(j.cancel_requested))
      .bind(20, j.request_id);
  s.step();
  j.seq = sqlite3_last_insert_rowid(db_);
}

void Store::update_job(const JobRecord& j) {
  std::lock_guard lock(mutex_);
  Statement s(db_,
              "UPDATE jobs SET state=?, stage=?, fraction=?, figures=?, history=?, stage_seconds=?, statistics=?, "
              "error=?, artifacts=?, started=?, finished=?, attempts=?, cancel_requested=? WHERE id=?");
  s.bind(1, j.state).bind(2, j.stage).bind(3, j.fraction).bind(4, j.figures.dump(-1, ' ', false, json::error_handler_t::replace)).bind(5, j.history.dump(-1, ' ', false, json::error_handler_t::replace))
      .bind(6, j.stage_seconds.dump(-1, ' ', false, json::error_handler_t::replace)).bind(7, j.statistics.dump(-1, ' ', false, json::error_handler_t::replace)).bind(8, j.error.dump(-1, ' ', false, json::error_handler_t::replace))
      .bind(9, artifacts_to_json(j.artifacts).dump(-1, ' ', false, json::error_handler_t::replace)).bind(10, j.started).bind(11, j.finished)
      .bind(12, std::int64_t(j.attempts)).bind(13, std::int64_t(j.cancel_requested)).bind(14, j.id);
  s.step();
}

std::optional<JobRecord> Store::find_job(const std::string& id) const {
  std::lock_guard lock(mutex_);
  Statement s(db_, (std::string("SELECT ") + job_columns + " FROM jobs WHERE id=?").c_str());
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return job_from_row(s);
}

std::vector<JobRecord> Store::list_jobs(const JobQuery& q) const {
  std::lock_guard lock(mutex_);
  std::string sql = std::string("SELECT ") + job_columns +
                    " FROM jobs WHERE owner=?1 AND seq < ?2 AND (?3='' OR state=?3) AND (?4='' OR kind=?4) "
                    "ORDER BY seq DESC LIMIT ?5";
  Statement s(db_, sql.c_str());
  s.bind(1, q.owner).bind(2, q.before_seq.value_or(INT64_MAX)).bind(3, q.state).bind(4, q.kind).bind(5, q.limit);
  std::vector<JobRecord> out;
  while (s.step()) out.push_back(job_from_row(s));
  return out;
}

std::vector<JobRecord> Store::unfinished_jobs() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, (std::string("SELECT ") + job_columns +
                    " FROM jobs WHERE state IN ('queued','running') ORDER BY seq").c_str());
  std::vector<JobRecord> out;
  while (s.step()) out.push_back(job_from_row(s));
  return out;
}

std::map<std::string, std::int64_t> Store::count_jobs_by_state() const {
  std::lock_guard lock(mutex_);
  Statement s(db_, "SELECT state, COUNT(*) FROM jobs GROUP BY state");
  std::map<std::string, std::int64_t> out;
  while (s.step()) out[s.text(0)] = s.integer(1);
  return out;
}

}  // namespace varimesh::server
