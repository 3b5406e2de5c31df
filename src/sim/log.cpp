// The log's sinks: in memory, and streamed to .npy or .csv in bounded memory.
#include "hfvc/sim/experiment.hpp"

#include "hfvc/supervisor/supervisor.hpp"

#include <algorithm>
#include <stdexcept>

namespace hfvc::sim {

const std::vector<double>& Log::column(const std::string& name) const {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return columns[i];
  throw std::out_of_range("log: no column '" + name + "'");
}

void Log::begin(const std::vector<std::string>& n) {
  names = n;
  columns.assign(names.size(), {});
}

void Log::row(const std::vector<double>& values) {
  for (std::size_t i = 0; i < values.size(); ++i) columns[i].push_back(values[i]);
}

namespace {
template <class Sink>
void replay(const Log& log, Sink&& sink) {
  sink.begin(log.names);
  std::vector<double> row(log.names.size());
  for (std::size_t r = 0; r < log.rows(); ++r) {
    for (std::size_t c = 0; c < row.size(); ++c) row[c] = log.columns[c][r];
    sink.row(row);
  }
  sink.end();
}
}  // namespace

void Log::writeCsv(const std::string& path) const { replay(*this, CsvLogWriter(path)); }
void Log::writeNpy(const std::string& path) const { replay(*this, NpyLogWriter(path)); }

// ---------------------------------------------------------------- .npy
// magic, version, header length, then the dict padded with spaces and a newline to a multiple
// of 64 bytes. The dict is sized for a 20-digit row count, so that end() can write the real
// count over it without moving the data.
std::string NpyLogWriter::header(std::uint64_t rows) const {
  std::string dict = "{'descr': [";
  for (std::size_t i = 0; i < names_.size(); ++i) dict += (i ? ", ('" : "('") + names_[i] + "', '<f8')";
  dict += "], 'fortran_order': False, 'shape': (";
  const std::size_t fixed = dict.size() + 20 + 5;  // 20 digits, then ",), }"
  dict += std::to_string(rows) + ",), }";
  const bool v2 = fixed + 1 + 10 > 65535;
  const std::size_t preamble = v2 ? 12 : 10;
  const std::size_t total = (preamble + fixed + 1 + 63) / 64 * 64;
  dict.append(total - preamble - dict.size() - 1, ' ');
  dict.push_back('\n');
  std::string head = "\x93NUMPY";
  head.push_back(static_cast<char>(v2 ? 2 : 1));
  head.push_back('\0');
  const std::size_t len = dict.size();
  for (std::size_t b = 0; b < (v2 ? 4u : 2u); ++b) head.push_back(static_cast<char>((len >> (8 * b)) & 0xff));
  return head + dict;
}

void NpyLogWriter::begin(const std::vector<std::string>& names) {
  static_assert(sizeof(double) == 8, "float64");
  const std::uint16_t probe = 1;
  if (*reinterpret_cast<const unsigned char*>(&probe) != 1) throw std::runtime_error("log: .npy needs a little-endian host");
  names_ = names;
  rows_ = 0;
  if (f_) {  // begun again without end(): that log is abandoned (and its stream off the buffer first)
    std::fclose(f_);
    f_ = nullptr;
  }
  f_ = std::fopen(path_.c_str(), "wb");
  if (!f_) throw std::runtime_error("log: cannot write '" + path_ + "'");
  // stdio's default (the file system's block, 4 KiB) made a write(2) every ~5 rows: 7 % of a
  // run of experiment 2 was in the kernel's write path (docs/performance.md)
  buffer_.resize(std::size_t{1} << 20);
  std::setvbuf(f_, buffer_.data(), _IOFBF, buffer_.size());
  const std::string h = header(0);
  ok_ = std::fwrite(h.data(), 1, h.size(), f_) == h.size();
}

void NpyLogWriter::row(const std::vector<double>& values) {
  if (!f_) return;
  ok_ = ok_ && std::fwrite(values.data(), sizeof(double), values.size(), f_) == values.size();
  ++rows_;
}

void NpyLogWriter::end() {
  if (!f_) throw std::runtime_error("log: '" + path_ + "' was not opened");
  const std::string h = header(rows_);
  ok_ = ok_ && std::fseek(f_, 0, SEEK_SET) == 0 && std::fwrite(h.data(), 1, h.size(), f_) == h.size();
  ok_ = (std::fclose(f_) == 0) && ok_;
  f_ = nullptr;
  if (!ok_) throw std::runtime_error("log: writing '" + path_ + "' failed (disk full?)");
}

NpyLogWriter::~NpyLogWriter() {
  if (f_) std::fclose(f_);
}

// ---------------------------------------------------------------- .csv
void CsvLogWriter::begin(const std::vector<std::string>& names) {
  f_ = std::fopen(path_.c_str(), "w");
  if (!f_) throw std::runtime_error("log: cannot write '" + path_ + "'");
  for (std::size_t i = 0; i < names.size(); ++i) std::fprintf(f_, "%s%s", i ? "," : "", names[i].c_str());
  std::fputc('\n', f_);
  state_col_ = std::find(names.begin(), names.end(), "state") - names.begin();
}

void CsvLogWriter::row(const std::vector<double>& values) {
  if (!f_) return;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (i) std::fputc(',', f_);
    if (i == state_col_)
      std::fputs(toString(static_cast<Mode>(static_cast<int>(values[i]))), f_);
    else
      std::fprintf(f_, "%.9g", values[i]);
  }
  ok_ = std::fputc('\n', f_) != EOF && ok_;
}

void CsvLogWriter::end() {
  if (!f_) throw std::runtime_error("log: '" + path_ + "' was not opened");
  ok_ = (std::fclose(f_) == 0) && ok_;
  f_ = nullptr;
  if (!ok_) throw std::runtime_error("log: writing '" + path_ + "' failed (disk full?)");
}

CsvLogWriter::~CsvLogWriter() {
  if (f_) std::fclose(f_);
}

}  // namespace hfvc::sim
