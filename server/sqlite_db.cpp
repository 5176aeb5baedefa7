#include "server/sqlite_db.h"

namespace envgrid {

SqliteDb::SqliteDb(const std::string& path) {
  if (sqlite3_open(path.c_str(), &db_) != SQLITE_OK)
    throw std::runtime_error(path + ": cannot open database: " + (db_ ? sqlite3_errmsg(db_) : "out of memory"));
  sqlite3_busy_timeout(db_, 20000);
  exec("PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL; PRAGMA foreign_keys=ON;");
}

SqliteDb::~SqliteDb() {
  for (auto& [sql, st] : statements_) sqlite3_finalize(st);
  if (db_) sqlite3_close(db_);
}

sqlite3_stmt* SqliteDb::prepared(const std::string& sql) {
  auto it = statements_.find(sql);
  if (it != statements_.end()) return it->second;
  // The SQL texts are the code's own (a few hundred); a bound keeps a mistake from growing it forever.
  if (statements_.size() >= 512) {
    for (auto& [text, st] : statements_) sqlite3_finalize(st);
    statements_.clear();
  }
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &st, nullptr) != SQLITE_OK)
    throw std::runtime_error("sqlite: " + std::string(sqlite3_errmsg(db_)) + " in: " + sql);
  statements_.emplace(sql, st);
  return st;
}

void SqliteDb::exec(const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    throw std::runtime_error("sqlite: " + msg);
  }
}

std::vector<SqlRow> SqliteDb::query(const std::string& sql, const std::vector<SqlValue>& params) {
  std::lock_guard<std::mutex> lock(statements_mutex_);
  sqlite3_stmt* st = prepared(sql);
  // Reset and unbound after every use, on every path: a statement left mid-step holds its read
  // transaction open.
  struct Done {
    sqlite3_stmt* st;
    ~Done() {
      sqlite3_reset(st);
      sqlite3_clear_bindings(st);
    }
  } done{st};
  for (size_t i = 0; i < params.size(); ++i) {
    int k = int(i) + 1;
    const SqlValue& v = params[i];
    if (std::holds_alternative<std::nullptr_t>(v)) sqlite3_bind_null(st, k);
    else if (std::holds_alternative<int64_t>(v)) sqlite3_bind_int64(st, k, std::get<int64_t>(v));
    else if (std::holds_alternative<double>(v)) sqlite3_bind_double(st, k, std::get<double>(v));
    else sqlite3_bind_text(st, k, std::get<std::string>(v).c_str(), -1, SQLITE_TRANSIENT);
  }
  std::vector<SqlRow> rows;
  for (;;) {
    int rc = sqlite3_step(st);
    if (rc == SQLITE_DONE) break;
    if (rc != SQLITE_ROW) throw std::runtime_error("sqlite: " + std::string(sqlite3_errmsg(db_)));
    SqlRow row;
    for (int c = 0; c < sqlite3_column_count(st); ++c) {
      switch (sqlite3_column_type(st, c)) {
        case SQLITE_INTEGER: row.emplace_back(int64_t(sqlite3_column_int64(st, c))); break;
        case SQLITE_FLOAT: row.emplace_back(sqlite3_column_double(st, c)); break;
        case SQLITE_NULL: row.emplace_back(nullptr); break;
        default: row.emplace_back(std::string(reinterpret_cast<const char*>(sqlite3_column_text(st, c)))); break;
      }
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace envgrid
