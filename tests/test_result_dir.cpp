// The output folder never loses a file that hfvc did not write (docs/simulation.md#output-folder).
// Every case has a precious file beside or inside the folder and checks it afterwards.
#include "hfvc/sim/result_dir.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using hfvc::sim::ResultDir;
using hfvc::sim::ResultDirError;

namespace {

std::string read(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

class ResultDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("hfvc_result_dir_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
    write(root_ / "precious.txt", "keep me");
    cwd_ = fs::current_path();
  }
  void TearDown() override {
    fs::current_path(cwd_);
    ::chmod(root_.c_str(), 0755);
    fs::remove_all(root_);
  }
  /// An earlier hfvc result in dir, holding `file` with `text`.
  void earlierResult(const fs::path& dir, const std::string& text = "old") {
    ResultDir r(dir.string());
    write(r.staging() / "summary.json", text);
    r.commit();
  }
  void expectPreciousIntact() const { EXPECT_EQ(read(root_ / "precious.txt"), "keep me"); }
  /// Nothing but `names` (and precious.txt) in root_: no temporary left behind.
  void expectOnly(std::initializer_list<std::string> names) const {
    std::set<std::string> want(names), got;
    want.insert("precious.txt");
    for (const auto& e : fs::directory_iterator(root_)) got.insert(e.path().filename().string());
    EXPECT_EQ(got, want);
  }
  fs::path root_, cwd_;
};

// A second commit() is an error naming it and changes nothing (found in review: it failed
// with "cannot list" the temporary folder, which the first commit had moved).
TEST_F(ResultDirTest, ASecondCommitIsAnErrorAndChangesNothing) {
  earlierResult(root_ / "run", "old");
  ResultDir r((root_ / "run").string());
  write(r.staging() / "summary.json", "new");
  r.commit();
  try {
    r.commit();
    ADD_FAILURE() << "no error";
  } catch (const ResultDirError& e) {
    EXPECT_NE(std::string(e.what()).find("commit() was already called"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read(root_ / "run" / "summary.json"), "new");
  expectPreciousIntact();
  expectOnly({"run"});
}

TEST_F(ResultDirTest, NewFolderIsCreatedAndMarked) {
  ResultDir r((root_ / "run").string());
  write(r.staging() / "summary.json", "new");
  r.commit();
  EXPECT_EQ(read(root_ / "run" / "summary.json"), "new");
  EXPECT_EQ(ResultDir::whyNotAResult(root_ / "run"), "");
  expectPreciousIntact();
  expectOnly({"run"});
}

TEST_F(ResultDirTest, EarlierResultIsReplacedWholly) {
  earlierResult(root_ / "run", "old");
  write(root_ / "run" / "summary.json", "old");
  {
    ResultDir r((root_ / "run").string());
    write(r.staging() / "log.npy", "new log");
    r.commit();
  }
  EXPECT_EQ(read(root_ / "run" / "log.npy"), "new log");
  EXPECT_FALSE(fs::exists(root_ / "run" / "summary.json"));  // the old result is gone as a whole
  expectPreciousIntact();
  expectOnly({"run"});
}

TEST_F(ResultDirTest, TrailingSlashOnAnEarlierResult) {
  earlierResult(root_ / "run");
  {
    ResultDir r((root_ / "run").string() + "//");
    EXPECT_EQ(r.target(), root_ / "run");
    EXPECT_EQ(r.staging().parent_path(), root_);  // a sibling, not "run/.partial"
    write(r.staging() / "summary.json", "new");
    r.commit();
  }
  EXPECT_EQ(read(root_ / "run" / "summary.json"), "new");
  expectPreciousIntact();
  expectOnly({"run"});
}

TEST_F(ResultDirTest, TrailingSlashOnSomeoneElsesFolderIsRefused) {
  fs::create_directories(root_ / "data");
  write(root_ / "data" / "mine.txt", "mine");
  EXPECT_THROW(ResultDir((root_ / "data").string() + "/"), ResultDirError);
  EXPECT_EQ(read(root_ / "data" / "mine.txt"), "mine");
  expectPreciousIntact();
  expectOnly({"data"});
}

TEST_F(ResultDirTest, SomeoneElsesFolderIsRefusedWithAClearError) {
  fs::create_directories(root_ / "data" / "sub");
  write(root_ / "data" / "mine.txt", "mine");
  try {
    ResultDir r((root_ / "data").string());
    FAIL() << "accepted a folder of other files";
  } catch (const ResultDirError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find((root_ / "data").string()), std::string::npos) << msg;  // names DIR
    EXPECT_NE(msg.find("not an hfvc result"), std::string::npos) << msg;
  }
  EXPECT_EQ(read(root_ / "data" / "mine.txt"), "mine");
  EXPECT_TRUE(fs::is_directory(root_ / "data" / "sub"));
  expectOnly({"data"});
}

TEST_F(ResultDirTest, AnEarlierResultWithAnAddedFileIsRefused) {
  earlierResult(root_ / "run");
  write(root_ / "run" / "notes.txt", "my notes");
  try {
    ResultDir r((root_ / "run").string());
    FAIL() << "would replace a result holding the user's notes";
  } catch (const ResultDirError& e) {
    EXPECT_NE(std::string(e.what()).find("notes.txt"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read(root_ / "run" / "notes.txt"), "my notes");
}

TEST_F(ResultDirTest, TheCurrentFolderIsRefused) {
  fs::current_path(root_);
  EXPECT_THROW(ResultDir("."), ResultDirError);
  EXPECT_THROW(ResultDir("./"), ResultDirError);
  expectPreciousIntact();
  expectOnly({});
}

TEST_F(ResultDirTest, TheParentFolderIsRefused) {
  fs::create_directories(root_ / "work");
  fs::current_path(root_ / "work");
  EXPECT_THROW(ResultDir(".."), ResultDirError);
  EXPECT_THROW(ResultDir("../work/.."), ResultDirError);
  expectPreciousIntact();
  expectOnly({"work"});
}

TEST_F(ResultDirTest, EvenAnEarlierResultIsRefusedAsTheCurrentFolder) {
  earlierResult(root_ / "run");
  fs::current_path(root_ / "run");
  EXPECT_THROW(ResultDir("."), ResultDirError);
  EXPECT_EQ(ResultDir::whyNotAResult(root_ / "run"), "");  // untouched
}

TEST_F(ResultDirTest, ASymlinkToAnEarlierResultReplacesItsTargetAndStaysALink) {
  earlierResult(root_ / "real");
  fs::create_directory_symlink(root_ / "real", root_ / "link");
  {
    ResultDir r((root_ / "link").string());
    EXPECT_EQ(r.target(), root_ / "real");
    write(r.staging() / "summary.json", "new");
    r.commit();
  }
  EXPECT_TRUE(fs::is_symlink(root_ / "link"));
  EXPECT_EQ(read(root_ / "link" / "summary.json"), "new");
  expectPreciousIntact();
  expectOnly({"real", "link"});
}

TEST_F(ResultDirTest, ASymlinkToSomeoneElsesFolderIsRefused) {
  fs::create_directories(root_ / "data");
  write(root_ / "data" / "mine.txt", "mine");
  fs::create_directory_symlink(root_ / "data", root_ / "link");
  EXPECT_THROW(ResultDir((root_ / "link").string()), ResultDirError);
  EXPECT_EQ(read(root_ / "data" / "mine.txt"), "mine");
  expectOnly({"data", "link"});
}

TEST_F(ResultDirTest, AFileIsRefused) {
  EXPECT_THROW(ResultDir((root_ / "precious.txt").string()), ResultDirError);
  expectPreciousIntact();
}

TEST_F(ResultDirTest, AnEmptyFolderIsUsed) {
  fs::create_directories(root_ / "empty");
  ResultDir r((root_ / "empty").string());
  write(r.staging() / "summary.json", "new");
  r.commit();
  EXPECT_EQ(read(root_ / "empty" / "summary.json"), "new");
  expectOnly({"empty"});
}

TEST_F(ResultDirTest, AReadOnlyFolderGivesAClearErrorAndTouchesNothing) {
  ::chmod(root_.c_str(), 0555);
  try {
    ResultDir r((root_ / "run").string());
    FAIL() << "wrote into a read-only folder";
  } catch (const ResultDirError& e) {
    EXPECT_NE(std::string(e.what()).find("read-only"), std::string::npos) << e.what();
  }
  ::chmod(root_.c_str(), 0755);
  expectPreciousIntact();
  expectOnly({});
}

TEST_F(ResultDirTest, ARunThatFailsHalfwayLeavesTheEarlierResultIntact) {
  earlierResult(root_ / "run", "old");
  try {
    ResultDir r((root_ / "run").string());
    write(r.staging() / "log.npy", "half a log");
    throw std::runtime_error("the simulation failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(read(root_ / "run" / "summary.json"), "old");
  EXPECT_EQ(ResultDir::whyNotAResult(root_ / "run"), "");
  expectPreciousIntact();
  expectOnly({"run"});  // the temporary is gone
}

TEST_F(ResultDirTest, AFolderChangedDuringTheRunIsNotReplaced) {
  earlierResult(root_ / "run", "old");
  ResultDir r((root_ / "run").string());
  write(root_ / "run" / "mine.txt", "added meanwhile");
  write(r.staging() / "summary.json", "new");
  EXPECT_THROW(r.commit(), ResultDirError);
  EXPECT_EQ(read(root_ / "run" / "mine.txt"), "added meanwhile");
  EXPECT_EQ(read(root_ / "run" / "summary.json"), "old");
}

TEST_F(ResultDirTest, StaleTemporariesOfDeadRunsAreRemovedAndNothingElse) {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ::waitpid(child, nullptr, 0);  // a pid that no longer runs
  const fs::path stale = root_ / (".run.hfvc-partial-" + std::to_string(child));
  fs::create_directories(stale);
  write(stale / ".hfvc-partial", "hfvc run in progress");
  write(stale / "log.npy", "half");
  // a running process's temporary (our parent's pid), and a look-alike without the marker
  const fs::path live = root_ / (".run.hfvc-partial-" + std::to_string(::getppid()));
  fs::create_directories(live);
  write(live / ".hfvc-partial", "x");
  const fs::path lookalike = root_ / (".run.hfvc-partial-" + std::to_string(child + 1000000));
  fs::create_directories(lookalike);
  write(lookalike / "mine.txt", "mine");
  {
    ResultDir r((root_ / "run").string());
    write(r.staging() / "summary.json", "new");
    r.commit();
  }
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(live / ".hfvc-partial"));
  EXPECT_EQ(read(lookalike / "mine.txt"), "mine");
  expectPreciousIntact();
}

TEST_F(ResultDirTest, TheTemporaryNameSaysWhatItIs) {
  ResultDir r((root_ / "run").string());
  EXPECT_EQ(r.staging().filename().string(), ".run.hfvc-partial-" + std::to_string(::getpid()));
  EXPECT_TRUE(fs::exists(r.staging() / ".hfvc-partial"));
}

TEST_F(ResultDirTest, DotDotAfterAMissingFolderIsRefused) {
  // folding "missing/.." as text would skip the symlinks before it
  fs::create_directories(root_ / "real");
  fs::create_directory_symlink(root_ / "real", root_ / "link");
  EXPECT_THROW(ResultDir((root_ / "missing" / ".." / "link" / "run").string()), ResultDirError);
  expectOnly({"real", "link"});
}

TEST_F(ResultDirTest, AReadOnlyAncestorIsRefusedBeforeCreatingAnything) {
  fs::create_directories(root_ / "ro");
  ::chmod((root_ / "ro").c_str(), 0555);
  EXPECT_THROW(ResultDir((root_ / "ro" / "sub" / "run").string()), ResultDirError);
  ::chmod((root_ / "ro").c_str(), 0755);
  EXPECT_TRUE(fs::is_empty(root_ / "ro"));
}

TEST_F(ResultDirTest, ParentsCreatedByAFailedRunAreRemoved) {
  { ResultDir r((root_ / "a" / "b" / "run").string()); }  // never committed
  expectOnly({});
  fs::create_directories(root_ / "a");
  write(root_ / "a" / "mine.txt", "mine");
  { ResultDir r((root_ / "a" / "b" / "run").string()); }
  expectOnly({"a"});
  EXPECT_EQ(read(root_ / "a" / "mine.txt"), "mine");
}

TEST_F(ResultDirTest, AStaleTemporaryHoldingAForeignFileIsKept) {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ::waitpid(child, nullptr, 0);
  const fs::path stale = root_ / (".run.hfvc-partial-" + std::to_string(child));
  fs::create_directories(stale);
  write(stale / ".hfvc-partial", "hfvc run in progress");
  write(stale / "log.npy", "half");
  write(stale / "notes.txt", "the user's");
  {
    ResultDir r((root_ / "run").string());
    r.commit();
  }
  EXPECT_EQ(read(stale / "notes.txt"), "the user's");
  EXPECT_TRUE(fs::exists(stale / "log.npy"));
}

TEST_F(ResultDirTest, AnEmptyFolderKeepsItsPermissions) {
  fs::create_directories(root_ / "shared");
  ::chmod((root_ / "shared").c_str(), 01777);
  {
    ResultDir r((root_ / "shared").string());
    r.commit();
  }
  struct stat st {};
  ASSERT_EQ(::stat((root_ / "shared").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 01777u);
}

}  // namespace
