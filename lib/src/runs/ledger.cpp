#include "granevo/runs/ledger.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "granevo/io/files.hpp"

namespace granevo::runs {

namespace fs = std::filesystem;

namespace {
double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
}  // namespace

Ledger::Ledger(fs::path path, double sync_interval_s) : path_(std::move(path)), sync_interval_s_(sync_interval_s) {
  if (path_.has_parent_path()) fs::create_directories(path_.parent_path());
  std::string text = fs::exists(path_) ? io::read_text(path_) : std::string();
  // Keep only complete lines; a kill during a write leaves at most one partial last line.
  const std::size_t complete = text.empty() ? 0 : text.rfind('\n') == std::string::npos ? 0 : text.rfind('\n') + 1;
  if (complete < text.size()) {
    repaired_bytes_ = text.size() - complete;
    text.resize(complete);
    if (::truncate(path_.c_str(), static_cast<off_t>(complete)) != 0)
      throw io::IoError("cannot repair " + path_.string() + ": " + std::strerror(errno));
  }
  std::size_t start = 0, line_number = 1;
  while (start < text.size()) {
    const std::size_t end = text.find('\n', start);
    const std::string line = text.substr(start, end - start);
    start = end + 1;
    if (line.empty()) continue;
    nlohmann::json record;
    try {
      record = nlohmann::json::parse(line);
    } catch (const nlohmann::json::parse_error& e) {
      throw io::IoError(path_.string() + ":" + std::to_string(line_number) + ": not a JSON record (" + e.what() + ")");
    }
    if (!record.contains("id") || !record["id"].is_string())
      throw io::IoError(path_.string() + ":" + std::to_string(line_number) + ": record has no string \"id\"");
    index_[record["id"].get<std::string>()] = records_.size();
    records_.push_back(std::move(record));
    ++line_number;
  }
  fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw io::IoError("cannot open " + path_.string() + " for appending: " + std::strerror(errno));
}

Ledger::~Ledger() {
  if (fd_ < 0) return;
  if (dirty_) ::fsync(fd_);
  ::close(fd_);
}

void Ledger::sync() {
  if (!dirty_) return;
  if (::fsync(fd_) != 0) throw io::IoError("cannot sync " + path_.string() + ": " + std::strerror(errno));
  dirty_ = false;
  last_sync_ = now_s();
}

void Ledger::append(const nlohmann::json& record) {
  if (!record.contains("id") || !record["id"].is_string())
    throw std::invalid_argument("ledger record needs a string \"id\"");
  const std::string id = record["id"].get<std::string>();
  if (index_.count(id)) throw std::logic_error("ledger already holds id " + id + " (an evaluation would be repeated)");
  const std::string line = record.dump() + "\n";
  std::size_t written = 0;
  while (written < line.size()) {
    const ssize_t n = ::write(fd_, line.data() + written, line.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw io::IoError("cannot append to " + path_.string() + ": " + std::strerror(errno));
    }
    written += static_cast<std::size_t>(n);
  }
  dirty_ = true;
  if (now_s() - last_sync_ >= sync_interval_s_) sync();
  index_[id] = records_.size();
  records_.push_back(record);
}

const nlohmann::json* Ledger::find(const std::string& id) const {
  const auto it = index_.find(id);
  return it == index_.end() ? nullptr : &records_[it->second];
}

std::vector<nlohmann::json> read_ledger(const fs::path& path) {
  std::vector<nlohmann::json> records;
  if (!fs::exists(path)) return records;
  const std::string text = io::read_text(path);
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = text.find('\n', start);
    if (end == std::string::npos) break;  // torn last line
    const std::string line = text.substr(start, end - start);
    start = end + 1;
    if (!line.empty()) records.push_back(nlohmann::json::parse(line));
  }
  return records;
}

}  // namespace granevo::runs
