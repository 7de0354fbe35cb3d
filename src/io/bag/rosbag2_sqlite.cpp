// rosbag2's sqlite3 storage (.db3) through libsqlite3: the `topics`/`messages` tables (Foxy to
// Humble) and the later files that add `schema`/`metadata` tables; both keep messages as CDR blobs.
#include <sqlite3.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <set>

#include "io/bag/bag_reader.hpp"
#include "io/bag/ros_image.hpp"

namespace frontier_seg::bag {

namespace {

class Db3Reader : public BagReader {
 public:
  explicit Db3Reader(const std::string& path) : file_(path) {
    // Read-only and immutable: no journal or lock files beside a bag that may sit on a read-only disk.
    std::string uri = "file:";
    for (char ch : path) {
      if (ch == '%' || ch == '?' || ch == '#') {
        char hex[4];
        std::snprintf(hex, sizeof hex, "%%%02X", static_cast<unsigned char>(ch));
        uri += hex;
      } else {
        uri += ch;
      }
    }
    uri += "?immutable=1";
    sqlite3* db = nullptr;
    const int rc = sqlite3_open_v2(uri.c_str(), &db, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr);
    db_.reset(db);  // closed by the member even when this constructor throws
    if (rc != SQLITE_OK)
      throw Error(ErrorKind::Input, path, std::string("cannot open as a rosbag2 sqlite3 file: ") + (db ? sqlite3_errmsg(db) : "out of memory"));
    std::set<std::string> tables;
    query("SELECT name FROM sqlite_master WHERE type='table'", [&](sqlite3_stmt* s) { tables.insert(text(s, 0)); });
    if (!tables.count("topics") || !tables.count("messages"))
      throw Error(ErrorKind::Input, path, "not a rosbag2 sqlite3 file: no 'topics' and 'messages' tables");
    query("SELECT id, name, type, serialization_format FROM topics ORDER BY id", [&](sqlite3_stmt* s) {
      TopicInfo t;
      t.name = text(s, 1);
      t.type = text(s, 2);
      t.encoding = text(s, 3);
      ids_.push_back(sqlite3_column_int64(s, 0));
      topics_.push_back(t);
    });
  }
  ~Db3Reader() override {
    if (stmt_) sqlite3_finalize(stmt_);
  }
  std::string format() const override { return "sqlite3"; }
  std::vector<TopicInfo> topics() override {
    if (!counted_) {
      query("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id", [&](sqlite3_stmt* s) {
        const auto id = sqlite3_column_int64(s, 0);
        for (std::size_t i = 0; i < ids_.size(); ++i)
          if (ids_[i] == id) topics_[i].count = static_cast<std::uint64_t>(sqlite3_column_int64(s, 1));
      });
      counted_ = true;
    }
    return topics_;
  }
  void select(const std::string& topic) override {
    if (stmt_) sqlite3_finalize(stmt_);
    stmt_ = nullptr;
    at_end_ = false;
    std::int64_t id = -1;
    for (std::size_t i = 0; i < ids_.size(); ++i)
      if (topics_[i].name == topic) id = ids_[i];
    // sqlite steps the result row by row (an ORDER BY without an index spills to its temp files).
    prepare("SELECT timestamp, data FROM messages WHERE topic_id = ? ORDER BY timestamp, id", &stmt_);
    sqlite3_bind_int64(stmt_, 1, id);
  }
  std::uint64_t skip(std::uint64_t n) override {
    // Stepping the rows without copying their blobs (sqlite still walks the sorted result).
    std::uint64_t done = 0;
    while (stmt_ && !at_end_ && done < n) {
      const int rc = sqlite3_step(stmt_);
      if (rc == SQLITE_DONE) {
        at_end_ = true;  // a further step would start the query again
        break;
      }
      if (rc != SQLITE_ROW) fail("reading messages");
      ++done;
    }
    return done;
  }
  bool seekable() const override { return true; }
  bool next(BagMessage& m) override {
    if (!stmt_ || at_end_) return false;
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_DONE) {
      at_end_ = true;
      return false;
    }
    if (rc != SQLITE_ROW) fail("reading messages");
    m.log_time = static_cast<std::uint64_t>(sqlite3_column_int64(stmt_, 0));
    const auto* p = static_cast<const std::uint8_t*>(sqlite3_column_blob(stmt_, 1));
    const int n = sqlite3_column_bytes(stmt_, 1);
    auto b = std::make_shared<Bytes>(p, p + std::max(n, 0));
    m.data = b->data();
    m.size = b->size();
    m.owner = std::move(b);
    return true;
  }

 private:
  static std::string text(sqlite3_stmt* s, int col) {
    const unsigned char* t = sqlite3_column_text(s, col);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  [[noreturn]] void fail(const std::string& doing) const {
    throw Error(ErrorKind::Input, file_, "sqlite3 error " + doing + ": " + sqlite3_errmsg(db_.get()) + " (not a rosbag2 file, or corrupt)");
  }
  void prepare(const char* sql, sqlite3_stmt** s) {
    if (sqlite3_prepare_v2(db_.get(), sql, -1, s, nullptr) != SQLITE_OK) fail(std::string("preparing '") + sql + "'");
  }
  template <class F> void query(const char* sql, F row) {
    sqlite3_stmt* s = nullptr;
    prepare(sql, &s);
    int rc;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) row(s);
    sqlite3_finalize(s);
    if (rc != SQLITE_DONE) fail(std::string("running '") + sql + "'");
  }
  std::string file_;
  struct Close {
    void operator()(sqlite3* d) const { sqlite3_close(d); }
  };
  std::unique_ptr<sqlite3, Close> db_;
  sqlite3_stmt* stmt_ = nullptr;
  bool at_end_ = false;
  std::vector<TopicInfo> topics_;
  std::vector<std::int64_t> ids_;
  bool counted_ = false;
};

}  // namespace

std::unique_ptr<BagReader> open_db3(const std::string& path) { return std::make_unique<Db3Reader>(path); }

void decode_db3_blob(const std::string& type, const std::uint8_t* p, std::size_t n) {
  const ImageKind k = image_kind(type);
  ImageMsg m = decode_cdr(k == ImageKind::None ? ImageKind::Raw : k, p, n, "db3 blob");
  (void)to_bgr(m, "db3 blob");
}

}  // namespace frontier_seg::bag
