// hfvc — the output folder of a run, written so that no run ever loses a file that hfvc did
// not write (docs/simulation.md#output-folder).
//
//   ResultDir out("some/dir/");   // resolves the path, refuses a folder that is not ours,
//                                 // creates the temporary sibling ".dir.hfvc-partial-PID"
//   write files into out.staging() ...
//   out.commit();                 // marks it as an hfvc result and swaps it into place
//
// Rules:
// - The path is made absolute and resolved (trailing slashes, ".", "..", symlinks), so a
//   symlink to a folder writes into the folder it points to and stays a symlink.
// - An existing DIR is replaced only if it is an earlier hfvc result: it carries the marker
//   file `.hfvc-result` that commit() writes, and holds nothing but the regular files listed in
//   that marker. Anything else (a folder of other files, a file, the current folder or one that
//   holds it) is refused with ResultDirError, before any file is touched.
// - Everything is written into a sibling temporary folder; commit() moves it into place with an
//   atomic exchange (Linux renameat2), so at every instant DIR holds either the earlier result or
//   the new one. A run that fails or is killed leaves DIR as it was, plus at most the temporary.
// - A run removes the stale temporaries of the same DIR that hfvc left (their process is gone),
//   only if they hold nothing but files hfvc writes; never anything else. Parent folders that a
//   failed run created are removed again (if still empty).
#pragma once

#include <filesystem>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace hfvc::sim {

/// An output folder that may not be written; what() names it and says why.
class ResultDirError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class ResultDir {
 public:
  /// The marker file of an hfvc result: first line kMarkerHeader, then one file name a line.
  static constexpr const char* kMarker = ".hfvc-result";
  static constexpr const char* kMarkerHeader = "hfvc result v1";
  /// Every file name a run of hfvc writes. A stale temporary holding anything else is kept.
  static constexpr const char* kKnownFiles[] = {".hfvc-partial", ".hfvc-result", "log.npy", "log.csv", "summary.json",
                                                "residual_force_velocity.png", "path_plane_and_top.png", "path_3d.png",
                                                "truth.csv", "paper_comparison.png", "run.mp4", ".run.mp4.partial", "video.json"};

  /// Checks `path` and creates the temporary sibling. Throws ResultDirError (nothing touched).
  explicit ResultDir(const std::string& path);
  /// Removes the temporary folder if commit() was not reached.
  ~ResultDir();
  ResultDir(const ResultDir&) = delete;
  ResultDir& operator=(const ResultDir&) = delete;

  const std::filesystem::path& target() const { return target_; }    ///< the resolved DIR
  const std::filesystem::path& staging() const { return staging_; }  ///< write the files here
  /// Writes the marker (the list of regular files in staging()) and moves staging() to DIR,
  /// replacing the earlier result. Throws ResultDirError; DIR is then as it was before. Once
  /// only: a second call throws and changes nothing.
  void commit();

  /// Why `dir` is not a replaceable hfvc result, or "" if it is one.
  static std::string whyNotAResult(const std::filesystem::path& dir);

 private:
  void removeStaleTemporaries() const;
  void removeCreatedParents() const noexcept;
  std::filesystem::path target_, staging_;
  std::vector<std::filesystem::path> created_;  ///< parent folders this run created, innermost first
  bool committed_ = false;
};

/// Removes a folder that hfvc made: its regular files, then the folder (which must then be
/// empty). Never recurses. Returns false, touching nothing, if it holds anything but regular
/// files named in `names` (when `names` is not empty).
bool removeOwnFolder(const std::filesystem::path& dir, const std::set<std::string>& names) noexcept;

}  // namespace hfvc::sim
