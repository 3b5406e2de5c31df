#include "hfvc/sim/result_dir.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <set>
#include <system_error>
#include <vector>

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

namespace fs = std::filesystem;

namespace hfvc::sim {
namespace {

constexpr const char* kPartialMarker = ".hfvc-partial";

std::string inQuotes(const fs::path& p) { return "'" + p.string() + "'"; }

/// a is b or an ancestor of b (both absolute and normalized)
bool isSameOrAncestor(const fs::path& a, const fs::path& b) {
  auto ia = a.begin(), ib = b.begin();
  for (; ia != a.end(); ++ia, ++ib)
    if (ib == b.end() || *ia != *ib) return false;
  return true;
}

fs::path resolve(const std::string& given) {
  if (given.empty()) throw ResultDirError("output folder: no path given");
  std::error_code ec;
  fs::path p = fs::absolute(fs::path(given), ec);
  if (ec) throw ResultDirError("output folder " + inQuotes(given) + ": " + ec.message());
  // ".." after a component that does not exist cannot be resolved (the OS would refuse it too;
  // folding it as text would skip the symlinks before it)
  {
    fs::path prefix;
    bool missing = false;
    for (const auto& part : p) {
      if (missing && part == "..")
        throw ResultDirError("output folder " + inQuotes(given) + ": '..' after '" + prefix.string() +
                             "', which does not exist");
      prefix /= part;
      if (!missing && !fs::exists(fs::symlink_status(prefix, ec))) missing = true;
    }
  }
  p = fs::weakly_canonical(p, ec);  // resolves the symlinks, ".", ".." of what exists
  if (ec) throw ResultDirError("output folder " + inQuotes(given) + ": cannot resolve: " + ec.message());
  p = p.lexically_normal();
  while (p.has_relative_path() && p.filename().empty()) p = p.parent_path();  // trailing '/'
  if (!p.has_relative_path()) throw ResultDirError("output folder " + inQuotes(given) + ": cannot be the root folder");
  return p;
}

/// Renames from -> to atomically; `exchange`: both exist and swap. Returns errno (0 on success).
int atomicRename(const fs::path& from, const fs::path& to, bool exchange) {
#if defined(RENAME_EXCHANGE) && defined(RENAME_NOREPLACE)
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), exchange ? RENAME_EXCHANGE : RENAME_NOREPLACE) == 0)
    return 0;
  if (errno != EINVAL && errno != ENOSYS) return errno;
#endif
  // the file system cannot exchange: three renames (a kill between them leaves the earlier result
  // as ".NAME.hfvc-partial-PID-aside", still a valid, marked result that a later run removes)
  if (!exchange) return ::rename(from.c_str(), to.c_str()) == 0 ? 0 : errno;
  const fs::path aside = from.string() + "-aside";  // ".NAME.hfvc-partial-PID-aside"
  if (::rename(to.c_str(), aside.c_str()) != 0) return errno;
  if (::rename(from.c_str(), to.c_str()) != 0) {
    const int e = errno;
    ::rename(aside.c_str(), to.c_str());
    return e;
  }
  return ::rename(aside.c_str(), from.c_str()) == 0 ? 0 : errno;
}

/// The names listed in a result's marker (with the marker itself), or {} if it has none.
std::set<std::string> listedFiles(const fs::path& dir) {
  std::ifstream in(dir / ResultDir::kMarker);
  std::string line;
  if (!std::getline(in, line) || line != ResultDir::kMarkerHeader) return {};
  std::set<std::string> listed{ResultDir::kMarker};
  while (std::getline(in, line))
    if (!line.empty()) listed.insert(line);
  return listed;
}

const std::set<std::string>& knownFiles() {
  static const std::set<std::string> k(std::begin(ResultDir::kKnownFiles), std::end(ResultDir::kKnownFiles));
  return k;
}

bool processAlive(long pid) { return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM); }

}  // namespace

bool removeOwnFolder(const fs::path& dir, const std::set<std::string>& names) noexcept {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_symlink(ec) || !e.is_regular_file(ec)) return false;
    if (!names.empty() && !names.count(e.path().filename().string())) return false;
  }
  if (ec) return false;
  for (const auto& e : fs::directory_iterator(dir, ec)) fs::remove(e.path(), ec);
  return fs::remove(dir, ec) && !ec;  // fails (and keeps it) unless now empty
}

std::string ResultDir::whyNotAResult(const fs::path& dir) {
  std::error_code ec;
  const fs::path marker = dir / kMarker;
  if (!fs::is_regular_file(fs::symlink_status(marker, ec)))
    return "it is not an hfvc result (no " + std::string(kMarker) + " marker file)";
  const std::set<std::string> listed = listedFiles(dir);
  if (listed.empty()) return "its " + std::string(kMarker) + " is not an hfvc marker";
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (!listed.count(name)) return "it holds '" + name + "', which hfvc did not write";
    if (e.is_symlink(ec) || !e.is_regular_file(ec)) return "'" + name + "' in it is not a regular file";
  }
  if (ec) return "cannot list it: " + ec.message();
  return "";
}

ResultDir::ResultDir(const std::string& path) : target_(resolve(path)) {
  std::error_code ec;
  const std::string what = "output folder " + inQuotes(target_) + (path != target_.string() ? " (from " + inQuotes(path) + ")" : "");
  const fs::path cwd = fs::weakly_canonical(fs::current_path(ec), ec);
  if (!ec && isSameOrAncestor(target_, cwd))
    throw ResultDirError(what + ": is the current folder or holds it; hfvc would not replace it. Give a new "
                                "subfolder, e.g. --out " + (target_ / "run").string());
  const auto st = fs::symlink_status(target_, ec);
  if (fs::exists(st)) {
    if (!fs::is_directory(st)) throw ResultDirError(what + ": exists and is not a folder; hfvc would not replace it");
    const bool empty = fs::is_empty(target_, ec);
    const std::string why = empty ? "" : whyNotAResult(target_);
    if (!why.empty())
      throw ResultDirError(what + ": exists and " + why + "; hfvc replaces only an earlier hfvc result. Choose "
                                  "another --out, or move the folder away");
  }
  const fs::path parent = target_.parent_path();
  // the nearest folder that exists must be writable (checked before creating anything in it)
  fs::path existing = parent;
  while (!fs::exists(fs::symlink_status(existing, ec)) && existing.has_relative_path()) {
    created_.push_back(existing);
    existing = existing.parent_path();
  }
  struct stat ps {};
  if (::stat(existing.c_str(), &ps) != 0 || ::access(existing.c_str(), W_OK) != 0 || (ps.st_mode & 0222) == 0)
    throw ResultDirError(what + ": the folder " + inQuotes(existing) + " is read-only (no write permission)");
  fs::create_directories(parent, ec);
  if (ec) {
    removeCreatedParents();
    throw ResultDirError(what + ": cannot create its parent folder: " + ec.message());
  }
  removeStaleTemporaries();
  staging_ = parent / ("." + target_.filename().string() + ".hfvc-partial-" + std::to_string(::getpid()));
  if (fs::exists(fs::symlink_status(staging_, ec))) removeOwnFolder(staging_, knownFiles());  // from a reused pid
  if (!fs::create_directory(staging_, ec) || ec) {
    removeCreatedParents();
    throw ResultDirError(what + ": cannot create the temporary folder " + inQuotes(staging_) + ": " +
                         (ec ? ec.message() : std::string("it exists")));
  }
  std::ofstream(staging_ / kPartialMarker) << "hfvc run in progress, pid " << ::getpid() << "\n";
}

ResultDir::~ResultDir() {
  if (committed_) return;
  if (!staging_.empty()) removeOwnFolder(staging_, knownFiles());
  removeCreatedParents();
}

void ResultDir::removeCreatedParents() const noexcept {
  std::error_code ec;
  for (const auto& d : created_) fs::remove(d, ec);  // innermost first; only if still empty
}

void ResultDir::removeStaleTemporaries() const {
  const std::string prefix = "." + target_.filename().string() + ".hfvc-partial-";
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(target_.parent_path(), ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) != 0 || name.size() == prefix.size()) continue;
    const std::string digits = name.substr(prefix.size());
    const bool aside = digits.size() > 6 && digits.compare(digits.size() - 6, 6, "-aside") == 0;
    const std::string pid_text = aside ? digits.substr(0, digits.size() - 6) : digits;
    if (pid_text.empty() || pid_text.find_first_not_of("0123456789") != std::string::npos || pid_text.size() > 9) continue;
    const long pid = std::stol(pid_text);
    if (pid == ::getpid() || processAlive(pid) || e.is_symlink(ec) || !e.is_directory(ec)) continue;
    // ours only: a run's temporary (partial marker, nothing but the files hfvc writes) or a
    // superseded, marked result (nothing but what its marker lists)
    if (whyNotAResult(e.path()).empty())
      removeOwnFolder(e.path(), listedFiles(e.path()));
    else if (fs::is_regular_file(fs::symlink_status(e.path() / kPartialMarker, ec)))
      removeOwnFolder(e.path(), knownFiles());
  }
}

void ResultDir::commit() {
  // once: staging() is gone, holds the earlier result on its way out (which a second swap would
  // move back over the new one), or holds a new result left there by a failed commit
  if (committed_) throw ResultDirError("output folder " + inQuotes(target_) + ": commit() was already called");
  std::error_code ec;
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(staging_, ec)) {
    const std::string name = e.path().filename().string();
    if (name == kPartialMarker || name == kMarker) continue;
    if (e.is_symlink(ec) || !e.is_regular_file(ec))
      throw ResultDirError("output folder: the run wrote '" + name + "', which is not a regular file");
    files.push_back(name);
  }
  if (ec) throw ResultDirError("output folder: cannot list " + inQuotes(staging_) + ": " + ec.message());
  {
    std::ofstream m(staging_ / kMarker);
    m << kMarkerHeader << "\n";
    for (const auto& f : files) m << f << "\n";
    m.close();
    if (!m) throw ResultDirError("output folder: cannot write " + inQuotes(staging_ / kMarker));
  }
  fs::remove(staging_ / kPartialMarker, ec);
  // DIR may have changed during the run: check again just before the swap
  const bool exists = fs::exists(fs::symlink_status(target_, ec));
  if (exists) {
    const std::string why = fs::is_directory(fs::symlink_status(target_, ec))
                                ? (fs::is_empty(target_, ec) ? "" : whyNotAResult(target_))
                                : "it is not a folder";
    if (!why.empty()) {
      committed_ = true;  // keep the new result where it is; the next run removes it
      throw ResultDirError("output folder " + inQuotes(target_) + ": changed during the run and " + why +
                           "; the new result is left in " + inQuotes(staging_));
    }
  }
  if (exists) {  // keep the folder's permissions (an empty folder the user made, or the earlier result)
    const auto perms = fs::status(target_, ec).permissions();
    if (!ec) fs::permissions(staging_, perms, ec);
  }
  if (const int e = atomicRename(staging_, target_, exists); e != 0)
    throw ResultDirError("output folder " + inQuotes(target_) + ": cannot move the result into place: " +
                         std::strerror(e));
  committed_ = true;
  if (exists) removeOwnFolder(staging_, listedFiles(staging_));  // now the earlier result (or the empty folder)
}

}  // namespace hfvc::sim
