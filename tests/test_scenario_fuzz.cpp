// Fuzzing the scenario loader: mutations of the shipped scenarios (byte flips, truncations,
// duplicated and deleted lines, random bytes) either load or throw ConfigError; nothing else
// escapes.
#include "hfvc/common/validation.hpp"
#include "hfvc/sim/scenario.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <unistd.h>

using namespace hfvc;

namespace {

const std::string kRoot = HFVC_SOURCE_DIR;

TEST(Fuzz, MutatedScenarioFilesLoadOrThrowConfigError) {
  std::vector<std::string> seeds;
  for (const char* s : {"exp1_link6_line", "exp2_link7_circle"}) {
    std::ifstream f(kRoot + "/experiments/" + s + ".yaml");
    std::stringstream ss;
    ss << f.rdbuf();
    seeds.push_back(ss.str());
  }
  char name[] = "/tmp/hfvc_fuzz_XXXXXX";
  close(mkstemp(name));
  std::mt19937 rng(777);
  int loaded = 0, rejected = 0;
  const int trials = 600;
  for (int trial = 0; trial < trials; ++trial) {
    std::string text = seeds[trial % seeds.size()];
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const std::size_t pos = rng() % text.size();
      switch (rng() % 6) {
        case 0: text[pos] = static_cast<char>(rng() % 256); break;                        // byte flip
        case 1: text.resize(pos); break;                                                   // truncation
        case 2: text.insert(pos, std::string(1 + rng() % 8, static_cast<char>(32 + rng() % 95))); break;
        case 3: {                                                                          // duplicate a line
          const std::size_t a = text.rfind('\n', pos), b = text.find('\n', pos);
          if (a != std::string::npos && b != std::string::npos) text.insert(b, text.substr(a, b - a));
          break;
        }
        case 4: {                                                                          // delete a line
          const std::size_t a = text.rfind('\n', pos), b = text.find('\n', pos);
          if (a != std::string::npos && b != std::string::npos) text.erase(a, b - a);
          break;
        }
        default: text.insert(pos, ": [\n"); break;                                         // broken structure
      }
      if (text.empty()) text = "x";
    }
    std::ofstream(name, std::ios::binary) << text;
    try {
      sim::loadScenario(name, {}, kRoot);
      ++loaded;
    } catch (const ConfigError& e) {
      ++rejected;
      EXPECT_GT(std::string(e.what()).size(), 5u);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "trial " << trial << ": not a ConfigError: " << e.what() << "\n--- file ---\n" << text;
    }
  }
  std::remove(name);
  RecordProperty("loaded", std::to_string(loaded));
  RecordProperty("rejected", std::to_string(rejected));
  EXPECT_GT(rejected, trials / 4) << "the mutations should break most files";
}

}  // namespace
