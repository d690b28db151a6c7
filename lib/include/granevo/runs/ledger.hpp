#pragma once
/// An append-only ledger of finished work (a campaign's DIR/evaluations.jsonl, the run
/// service's DIR/runs.jsonl): one JSON object a line, each handed to the kernel (write(2)) the
/// moment its evaluation finishes, so a process killed at any moment (kill -9) loses nothing
/// that finished. fsync(2), which guards against a crash
/// of the whole machine, runs at most once per `sync_interval_s` and at every sync() (the
/// campaign syncs before each checkpoint): a power cut loses at most that last interval. A
/// torn last line (killed mid-write) is dropped when the ledger is reopened.
///   Ledger ledger(dir / "evaluations.jsonl");
///   if (auto r = ledger.find("g0003-c05-r1")) reuse(*r); else ledger.append(record);
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace granevo::runs {

class Ledger {
public:
  /// Opens (creating if needed) and reads the ledger. Every record needs a unique "id".
  explicit Ledger(std::filesystem::path path, double sync_interval_s = 1.0);
  ~Ledger();
  Ledger(const Ledger&) = delete;
  Ledger& operator=(const Ledger&) = delete;

  /// Appends one record (must have a string "id" not already present).
  void append(const nlohmann::json& record);
  /// Flushes everything appended to the disk (fsync).
  void sync();
  [[nodiscard]] const std::vector<nlohmann::json>& records() const { return records_; }
  [[nodiscard]] const nlohmann::json* find(const std::string& id) const;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  /// Bytes of a torn last line dropped when the ledger was opened (0 normally).
  [[nodiscard]] std::size_t repaired_bytes() const { return repaired_bytes_; }

private:
  std::filesystem::path path_;
  int fd_ = -1;
  std::vector<nlohmann::json> records_;
  std::unordered_map<std::string, std::size_t> index_;
  std::size_t repaired_bytes_ = 0;
  double sync_interval_s_ = 1.0;
  double last_sync_ = 0.0;  // steady-clock seconds
  bool dirty_ = false;
};

/// Reads a ledger without opening it for writing (reports, plots, another process): every
/// complete line, a torn last line ignored.
[[nodiscard]] std::vector<nlohmann::json> read_ledger(const std::filesystem::path& path);

}  // namespace granevo::runs
