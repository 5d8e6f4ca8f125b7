// Replays fuzz inputs without libFuzzer: every file given (directories are walked), then seeded corruptions of
// each: truncations, byte flips, byte runs zeroed, lines dropped and duplicated. A crash or sanitizer report fails
// the test; the target itself decides which exceptions are expected (it catches the reader's error type).
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

void run(const std::string& s) { LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()); }

std::string slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::size_t corrupt_and_run(const std::string& seed, std::mt19937_64& rng) {
  std::size_t runs = 0;
  const std::size_t n = seed.size();
  // Truncations: at every 1/64 of the file, and at the first 64 bytes.
  for (std::size_t k = 0; k <= 64 && n > 0; ++k) {
    run(seed.substr(0, n * k / 64));
    ++runs;
  }
  for (std::size_t k = 0; k < std::min<std::size_t>(n, 64); ++k) {
    run(seed.substr(0, k));
    ++runs;
  }
  std::uniform_int_distribution<std::size_t> pos(0, n ? n - 1 : 0);
  const char kBytes[] = {'\0', '\n', ' ', '-', '9', 'e', '.', '\xff', '\x80', '1'};
  for (int i = 0; i < 300 && n > 0; ++i) {
    std::string s = seed;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) {
      const std::size_t at = pos(rng);
      s[at] = (rng() & 1) ? static_cast<char>(rng()) : kBytes[rng() % sizeof(kBytes)];
    }
    run(s);
    ++runs;
  }
  for (int i = 0; i < 30 && n > 8; ++i) {  // zeroed runs (break counts, offsets, checksums)
    std::string s = seed;
    const std::size_t at = pos(rng), len = 1 + rng() % 16;
    for (std::size_t j = at; j < std::min(n, at + len); ++j) s[j] = '\0';
    run(s);
    ++runs;
  }
  std::vector<std::string> lines;  // line drops and duplications (text formats)
  {
    std::size_t start = 0;
    for (std::size_t i = 0; i <= n; ++i)
      if (i == n || seed[i] == '\n') {
        lines.push_back(seed.substr(start, i - start + (i < n ? 1 : 0)));
        start = i + 1;
      }
  }
  for (int i = 0; i < 60 && lines.size() > 1; ++i) {
    std::vector<std::string> l = lines;
    const std::size_t at = rng() % l.size();
    if (i % 2) {
      l.erase(l.begin() + static_cast<long>(at));
    } else {
      l.insert(l.begin() + static_cast<long>(at), l[at]);
    }
    std::string s;
    for (auto& x : l) s += x;
    run(s);
    ++runs;
  }
  return runs;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::filesystem::path> files;
  for (int i = 1; i < argc; ++i) {
    const std::filesystem::path p(argv[i]);
    if (std::filesystem::is_directory(p)) {
      for (auto& e : std::filesystem::recursive_directory_iterator(p))
        if (e.is_regular_file()) files.push_back(e.path());
    } else {
      files.push_back(p);
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    std::fprintf(stderr, "replay: no input files\n");
    return 2;
  }
  std::mt19937_64 rng(20261214);  // seeded: the same corruptions every run
  std::size_t runs = 0;
  for (const auto& f : files) {
    const std::string seed = slurp(f);
    run(seed);
    runs += 1 + corrupt_and_run(seed, rng);
  }
  std::printf("replay: %zu files, %zu inputs, no crash\n", files.size(), runs);
  return 0;
}
