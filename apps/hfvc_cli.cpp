// hfvc — command-line runner for scenarios.
//
//   hfvc run SCENARIO.yaml --out DIR [--set key=value ...] [--log npy|csv|both] [--no-plots]
//            [--video [--views 1|2]]
//       simulates, then writes DIR/log.npy (default; or log.csv, or both), DIR/summary.json
//       and DIR/*.png; with --video also DIR/run.mp4 and DIR/video.json (scripts/render_video.py)
//   hfvc render DIR [--views 1|2]
//       renders DIR/run.mp4 for an earlier result (replacing its video, if any; nothing else changes)
//   hfvc sweep SWEEP.yaml --out DIR [--address ADDR] [--workers N] [--set key=value ...] [--no-report]
//       a Monte Carlo campaign on Ray (python/hfvc/sweep.py, docs/sweeps.md); resumable
//   hfvc validate SCENARIO.yaml [--set key=value ...]
//       checks every parameter without running
//   hfvc params
//       prints the parameter reference (key, type, unit, default, range) as Markdown
//
// Exit codes: 0 ok, 1 run or plotting failed or DIR may not be written, 2 invalid command line
// or scenario. DIR is replaced only if it is an earlier hfvc result (docs/simulation.md#output-folder).
#include "hfvc/common/validation.hpp"
#include "hfvc/sim/experiment.hpp"
#include "hfvc/sim/result_dir.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

#ifndef HFVC_SOURCE_DIR
#define HFVC_SOURCE_DIR "."
#endif
#ifndef HFVC_PYTHON
#define HFVC_PYTHON "python3"
#endif

namespace fs = std::filesystem;
using namespace hfvc;

namespace {

int usage(std::ostream& os = std::cerr, int code = 2) {
  os << "usage: hfvc run SCENARIO.yaml --out DIR [--set key=value ...] [--log npy|csv|both] [--no-plots]\n"
               "                [--video [--views 1|2]]\n"
               "       hfvc render DIR [--views 1|2]\n"
               "       hfvc sweep SWEEP.yaml --out DIR [--address ADDR] [--workers N] [--set key=value ...] [--no-report]\n"
               "       hfvc validate SCENARIO.yaml [--set key=value ...]\n"
               "       hfvc params\n";
  return code;
}

struct Args {
  bool help = false;        ///< --help / -h as a token of its own, or `help` as the command
  std::string cmd, scenario, out;
  std::vector<std::pair<std::string, std::string>> sets;
  bool plots = true;
  bool log_given = false;
  bool video = false;
  std::string views;        ///< "" (default 1) | 1 | 2
  std::string log = "npy";  ///< npy | csv | both
};

bool parse(int argc, char** argv, Args& a) {
  if (argc < 2) return false;
  a.cmd = argv[1];
  a.help = a.cmd == "help" || a.cmd == "--help" || a.cmd == "-h";
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--help" || s == "-h") {  // (an option's value is consumed with its option below)
      a.help = true;
    } else if (s == "--out" && i + 1 < argc) {
      a.out = argv[++i];
    } else if (s == "--set" && i + 1 < argc) {
      const std::string kv = argv[++i];
      const auto eq = kv.find('=');
      if (eq == std::string::npos || eq == 0) {
        std::cerr << "hfvc: --set expects key=value (got '" << kv << "')\n";
        return false;
      }
      a.sets.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    } else if (s == "--log" && i + 1 < argc) {
      a.log = argv[++i];
      a.log_given = true;
      if (a.log != "npy" && a.log != "csv" && a.log != "both") {
        std::cerr << "hfvc: --log must be one of npy | csv | both (got '" << a.log << "')\n";
        return false;
      }
    } else if (s == "--no-plots") {
      a.plots = false;
    } else if (s == "--video") {
      a.video = true;
    } else if (s == "--views" && i + 1 < argc) {
      a.views = argv[++i];
      if (a.views != "1" && a.views != "2") {
        std::cerr << "hfvc: --views must be 1 or 2 (got '" << a.views << "')\n";
        return false;
      }
    } else if (a.scenario.empty() && s.rfind("--", 0) != 0) {
      a.scenario = s;
    } else {
      std::cerr << "hfvc: unexpected argument '" << s << "'\n";
      return false;
    }
  }
  return true;
}

// A '|' inside a cell (|F_hat|, "true | false") would end the Markdown cell: escape it.
std::string cell(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

void printParams() {
  std::cout << "| key | type | unit | default | range | description |\n|---|---|---|---|---|---|\n";
  for (const auto& p : sim::scenarioSchema())
    std::cout << "| `" << p.key << "` | " << p.type << " | " << p.unit << " | `" << p.default_value << "` | "
              << cell(p.range) << " | " << cell(p.description) << " |\n";
}

/// Runs a program with these arguments, no shell (so no name is ever interpreted), and waits.
/// Returns "" on exit code 0, else what went wrong.
std::string runProgram(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (const int e = posix_spawnp(&pid, argv[0], nullptr, nullptr, argv.data(), environ); e != 0)
    return "cannot start '" + args[0] + "': " + std::strerror(e);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return std::string("waitpid: ") + std::strerror(errno);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return "";
  return "'" + args[0] + " " + args[1] + "' " +
         (WIFEXITED(status) ? "exited with " + std::to_string(WEXITSTATUS(status))
                            : "was killed by signal " + std::to_string(WTERMSIG(status)));
}

/// Refuses a run whose log would not fit on the disk of the output folder (with 10 % and
/// 16 MiB to spare). The .npy log is exactly 8 bytes a value; CSV is at most 16 characters a value.
void checkDiskSpace(const sim::Scenario& s, const std::string& log, const fs::path& dir) {
  const double values = static_cast<double>(sim::logRows(s)) * static_cast<double>(sim::logColumnNames(s.q0.size()).size());
  const double need = values * ((log != "csv" ? 8.0 : 0.0) + (log != "npy" ? 16.0 : 0.0)) * 1.1 + 16.0 * (1 << 20);
  std::error_code ec;
  const fs::space_info sp = fs::space(dir, ec);
  if (ec) return;  // unknown: the writers report a full disk as an error
  if (need > static_cast<double>(sp.available)) {
    std::ostringstream os;
    os.precision(3);
    os << "the log of " << sim::logRows(s) << " rows would need about " << need / 1e9 << " GB, but "
       << dir.parent_path().string() << " has " << static_cast<double>(sp.available) / 1e9
       << " GB free; shorten duration, raise log_decimation, or choose --log npy";
    throw std::runtime_error(os.str());
  }
}

/// scripts/render_video.py: renders the result in `from` into `to` (run.mp4, video.json).
std::string renderVideo(const fs::path& from, const fs::path& to, const std::string& views) {
  const std::string script = std::string(HFVC_SOURCE_DIR) + "/scripts/render_video.py";
  return runProgram({HFVC_PYTHON, script, from.string(), "--to", to.string(), "--views", views.empty() ? "1" : views});
}

/// hfvc render DIR: a new video for an earlier result, written through a ResultDir like a run,
/// so that a failed or interrupted render leaves DIR exactly as it was.
int renderExisting(const Args& a) {
  const fs::path dir = a.scenario;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    std::cerr << "hfvc: render: '" << dir.string() << "' is not a folder\n";
    return 2;
  }
  if (const std::string why = sim::ResultDir::whyNotAResult(dir); !why.empty()) {
    std::cerr << "hfvc: render: '" << dir.string() << "': " << why << "; give the folder of an hfvc run\n";
    return 2;
  }
  {
    const fs::path abs = fs::weakly_canonical(fs::absolute(dir), ec), cwd = fs::weakly_canonical(fs::current_path(), ec);
    if (!ec && (cwd == abs || cwd.string().rfind(abs.string() + "/", 0) == 0)) {
      std::cerr << "hfvc: render: '" << dir.string() << "' is the current folder or holds it, and the render replaces "
                << "the folder as a whole; run it from outside, e.g. cd .. && hfvc render " << abs.filename().string()
                << "\n";
      return 2;
    }
  }
  try {
    sim::ResultDir out(dir.string());
    // the earlier files, copied (never linked: nothing in DIR is ever written through)
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string name = e.path().filename().string();
      if (name == sim::ResultDir::kMarker || name == "run.mp4" || name == "video.json") continue;
      fs::copy_file(e.path(), out.staging() / name);
      fs::last_write_time(out.staging() / name, fs::last_write_time(e.path()));  // the copy keeps its time
    }
    std::cout << "rendering " << dir.string() << "/run.mp4 ...\n" << std::flush;
    if (const std::string err = renderVideo(dir, out.staging(), a.views); !err.empty())
      throw std::runtime_error("rendering failed: " + err);
    out.commit();
    std::cout << "wrote " << out.target().string() << "/run.mp4\n";
  } catch (const std::exception& e) {
    std::cerr << "hfvc: render failed: " << e.what() << "\n";
    return 1;  // ~ResultDir removes the temporary folder; DIR is as it was
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::string(argv[1]) == "sweep") {
    // the sweep driver is Python (Ray): this process becomes it, so Ctrl-C reaches it directly
    std::vector<char*> args = {const_cast<char*>(HFVC_PYTHON), const_cast<char*>("-m"), const_cast<char*>("hfvc.sweep")};
    for (int i = 2; i < argc; ++i) args.push_back(argv[i]);
    args.push_back(nullptr);
    execv(HFVC_PYTHON, args.data());
    std::cerr << "hfvc: sweep: cannot start '" << HFVC_PYTHON << "': " << std::strerror(errno)
              << " (run scripts/setup.sh)\n";
    return 1;
  }
  Args a;
  const bool parsed = parse(argc, argv, a);
  // help, asked for anywhere (`hfvc run --help`, `hfvc help run`): the usage on stdout, success
  if (a.help) return usage(std::cout, 0);
  if (!parsed) return usage();
  if (a.cmd != "run" && a.cmd != "validate" && a.cmd != "render" && a.cmd != "params") {
    std::cerr << "hfvc: unknown command '" << a.cmd << "' (one of run, render, sweep, validate, params)\n";
    return usage();
  }
  // options another command would take are refused, not silently ignored
  const bool run_options = !a.out.empty() || a.log_given || !a.plots || a.video || !a.views.empty();
  if (a.cmd == "params" && (run_options || !a.scenario.empty() || !a.sets.empty())) {
    std::cerr << "hfvc: params takes no arguments\n";
    return usage();
  }
  if (a.cmd == "validate" && run_options) {
    std::cerr << "hfvc: validate takes a scenario and --set only (--out, --log, --no-plots, --video, --views are run's)\n";
    return usage();
  }
  if (a.cmd == "params") {
    printParams();
    return 0;
  }
  if (a.cmd == "render") {
    if (a.scenario.empty()) {
      std::cerr << "hfvc: render needs the folder of an earlier run (hfvc render DIR)\n";
      return usage();
    }
    if (!a.out.empty() || !a.sets.empty() || a.video || !a.plots || a.log_given) {
      std::cerr << "hfvc: render takes a folder and --views only (--out, --set, --log, --no-plots, --video are run's)\n";
      return usage();
    }
    return renderExisting(a);
  }
  if (!a.views.empty() && !a.video) {
    std::cerr << "hfvc: --views needs --video\n";
    return 2;
  }
  if (a.scenario.empty()) {
    std::cerr << "hfvc: " << a.cmd << " needs a scenario (hfvc " << a.cmd << " SCENARIO.yaml ...)\n";
    return usage();
  }
  if (a.cmd == "run" && a.out.empty()) {
    std::cerr << "hfvc: run needs --out DIR\n";
    return 2;
  }
  sim::Scenario s;
  try {
    s = sim::loadScenario(a.scenario, a.sets, HFVC_SOURCE_DIR);
  } catch (const std::exception& e) {
    std::cerr << "hfvc: invalid scenario '" << a.scenario << "': " << e.what() << "\n";
    return 2;
  }
  if (a.cmd == "validate") {
    std::cout << "ok: " << a.scenario << " (" << s.name << ", " << s.duration << " s)\n";
    return 0;
  }
  // The output folder: resolved, checked (never replaces what hfvc did not write) and written
  // through a temporary sibling that is swapped into place at the end (docs/simulation.md).
  std::unique_ptr<sim::ResultDir> out;
  try {
    out = std::make_unique<sim::ResultDir>(a.out);
    checkDiskSpace(s, a.log, out->staging());
  } catch (const std::exception& e) {
    std::cerr << "hfvc: " << e.what() << "\n";
    return 1;
  }
  try {
    // the log is streamed to disk while the run goes: memory does not grow with the duration
    std::vector<std::unique_ptr<sim::LogSink>> files;
    if (a.log != "csv") files.push_back(std::make_unique<sim::NpyLogWriter>((out->staging() / "log.npy").string()));
    if (a.log != "npy") files.push_back(std::make_unique<sim::CsvLogWriter>((out->staging() / "log.csv").string()));
    sim::RunOptions opt;
    opt.keep_log = false;
    for (auto& f : files) opt.sinks.push_back(f.get());
    const sim::RunResult r = sim::runExperiment(s, opt);
    r.writeSummaryJson((out->staging() / "summary.json").string());
    if (a.plots) {
      const std::string script = std::string(HFVC_SOURCE_DIR) + "/scripts/plot_run.py";
      if (const std::string err = runProgram({HFVC_PYTHON, script, out->staging().string()}); !err.empty())
        throw std::runtime_error("plotting failed: " + err);
    }
    std::string video_error;
    if (a.video) {
      std::cout << "rendering the video ...\n" << std::flush;
      video_error = renderVideo(out->staging(), out->staging(), a.views);
      std::error_code ec;
      if (!video_error.empty()) fs::remove(out->staging() / ".run.mp4.partial", ec);  // a renderer that died hard
    }
    out->commit();  // the run is kept even if its video failed
    if (!video_error.empty()) {
      std::cerr << "hfvc: the run is in " << out->target().string() << ", but rendering its video failed: "
                << video_error << " (see above); render it again with: hfvc render " << out->target().string() << "\n";
      return 1;
    }
    std::cout << s.name << ": simulated " << s.duration << " s in " << r.wall_time << " s ("
              << s.duration / r.wall_time << "x real time); results in " << out->target().string() << "\n";
    for (const auto& [k, m] : r.metrics) std::cout << "  " << k << " = " << m.value << " " << m.unit << "\n";
    // the window metrics are nan when nothing was logged in their window: say why, once
    const auto w = r.metrics.find("window_samples"), e = r.metrics.find("engage_delay");
    if (w != r.metrics.end() && w->second.value == 0.0)
      std::cout << "  (the window metrics are nan: no sample from engagement + 1 s to the extra push at "
                << "human.t_extra_push = " << s.human.t_extra_push << " s"
                << (e != r.metrics.end() && std::isnan(e->second.value) ? "; the arm never engaged)\n" : ")\n");
  } catch (const std::exception& e) {
    std::cerr << "hfvc: run failed: " << e.what() << "\n";
    return 1;  // ~ResultDir removes the temporary folder; DIR is as it was
  }
  return 0;
}
