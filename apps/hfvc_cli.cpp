// hfvc — command-line runner for scenarios.
//
//   hfvc run SCENARIO.yaml --out DIR [--set key=value ...] [--log npy|csv|both] [--no-plots]
//       simulates, then writes DIR/log.npy (default; or log.csv, or both), DIR/summary.json
//       and DIR/*.png
//   hfvc validate SCENARIO.yaml [--set key=value ...]
//       checks every parameter without running
//   hfvc params
//       prints the parameter reference (key, type, unit, default, range) as Markdown
//
// Exit codes: 0 ok, 1 run or plotting failed, 2 invalid command line or scenario.
#include "hfvc/common/validation.hpp"
#include "hfvc/sim/experiment.hpp"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#ifndef HFVC_SOURCE_DIR
#define HFVC_SOURCE_DIR "."
#endif
#ifndef HFVC_PYTHON
#define HFVC_PYTHON "python3"
#endif

namespace fs = std::filesystem;
using namespace hfvc;

namespace {

int usage() {
  std::cerr << "usage: hfvc run SCENARIO.yaml --out DIR [--set key=value ...] [--log npy|csv|both] [--no-plots]\n"
               "       hfvc validate SCENARIO.yaml [--set key=value ...]\n"
               "       hfvc params\n";
  return 2;
}

struct Args {
  std::string cmd, scenario, out;
  std::vector<std::pair<std::string, std::string>> sets;
  bool plots = true;
  std::string log = "npy";  ///< npy | csv | both
};

bool parse(int argc, char** argv, Args& a) {
  if (argc < 2) return false;
  a.cmd = argv[1];
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--out" && i + 1 < argc) {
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
      if (a.log != "npy" && a.log != "csv" && a.log != "both") {
        std::cerr << "hfvc: --log must be one of npy | csv | both (got '" << a.log << "')\n";
        return false;
      }
    } else if (s == "--no-plots") {
      a.plots = false;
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

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (!parse(argc, argv, a)) return usage();
  if (a.cmd == "params") {
    printParams();
    return 0;
  }
  if ((a.cmd != "run" && a.cmd != "validate") || a.scenario.empty()) return usage();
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
  // Write into a temporary folder and move it into place at the end: a failed run leaves no
  // partial output under DIR.
  const fs::path out(a.out);
  const fs::path tmp = fs::path(out.string() + ".partial");
  try {
    fs::remove_all(tmp);
    fs::create_directories(tmp);
    const sim::RunResult r = sim::runExperiment(s);
    if (a.log != "csv") r.log.writeNpy((tmp / "log.npy").string());
    if (a.log != "npy") r.log.writeCsv((tmp / "log.csv").string());
    r.writeSummaryJson((tmp / "summary.json").string());
    if (a.plots) {
      const std::string cmd = std::string("\"") + HFVC_PYTHON + "\" \"" + HFVC_SOURCE_DIR + "/scripts/plot_run.py\" \"" +
                              tmp.string() + "\"";
      if (std::system(cmd.c_str()) != 0) throw std::runtime_error("plotting failed: " + cmd);
    }
    fs::remove_all(out);
    fs::rename(tmp, out);
    std::cout << s.name << ": simulated " << s.duration << " s in " << r.wall_time << " s ("
              << s.duration / r.wall_time << "x real time); results in " << out.string() << "\n";
    for (const auto& [k, m] : r.metrics) std::cout << "  " << k << " = " << m.value << " " << m.unit << "\n";
  } catch (const std::exception& e) {
    fs::remove_all(tmp);
    std::cerr << "hfvc: run failed: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
