// A thin RAII layer over the SQLite C API: one connection, prepared statements with bound values, kept
// prepared by their SQL text (preparing was most of a small query's cost: the job list of 1,000 jobs
// took 200 ms).
#pragma once
#include <sqlite3.h>

#include <cstdint>
#include <mutex>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <variant>
#include <vector>

namespace envgrid {

using SqlValue = std::variant<std::nullptr_t, int64_t, double, std::string>;
using SqlRow = std::vector<SqlValue>;

class SqliteDb {
 public:
  explicit SqliteDb(const std::string& path);
  ~SqliteDb();
  SqliteDb(const SqliteDb&) = delete;
  SqliteDb& operator=(const SqliteDb&) = delete;

  void exec(const std::string& sql);
  // Runs one statement with bound parameters; returns all result rows.
  std::vector<SqlRow> query(const std::string& sql, const std::vector<SqlValue>& params = {});
  // The first column of the first row, null when there is none: a count, a sum, one field.
  SqlValue scalar(const std::string& sql, const std::vector<SqlValue>& params = {}) {
    auto rows = query(sql, params);
    return rows.empty() || rows[0].empty() ? SqlValue(nullptr) : rows[0][0];
  }
  int64_t changes() const { return sqlite3_changes(db_); }
  // Runs `body` in one write transaction: committed when it returns, rolled back when it throws.
  template <class Body>
  void transaction(Body&& body) {
    exec("BEGIN IMMEDIATE");
    try {
      body();
      exec("COMMIT");
    } catch (...) {
      exec("ROLLBACK");
      throw;
    }
  }

  static int64_t as_int(const SqlValue& v) { return std::holds_alternative<int64_t>(v) ? std::get<int64_t>(v) : 0; }
  static double as_real(const SqlValue& v) {
    return std::holds_alternative<double>(v)    ? std::get<double>(v)
           : std::holds_alternative<int64_t>(v) ? double(std::get<int64_t>(v))
                                                : 0.0;
  }
  static std::string as_text(const SqlValue& v) {
    return std::holds_alternative<std::string>(v) ? std::get<std::string>(v) : "";
  }
  static bool is_null(const SqlValue& v) { return std::holds_alternative<std::nullptr_t>(v); }

 private:
  sqlite3_stmt* prepared(const std::string& sql);
  sqlite3* db_ = nullptr;
  std::mutex statements_mutex_;  // a cached statement runs for one query at a time
  std::unordered_map<std::string, sqlite3_stmt*> statements_;
};

}  // namespace envgrid
