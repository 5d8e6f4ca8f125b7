// The tensorhap-build command line, run as a process: build, info, check, query, and how it fails (exit code 2,
// one line naming the file, line or node, and no half-written output).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <regex>
#include <string>

#include "../common/test_meshes.h"
#include "tensorhap/bank/bank.h"
#include "tensorhap/builder/evaluate.h"

namespace tensorhap::builder {
namespace {

namespace fs = std::filesystem;
using fixtures::box_node;

const std::string kTool = TENSORHAP_BINARY_DIR "/offline/tensorhap-build";
constexpr int kNx = 8, kNy = 2, kNz = 2;

struct Outcome {
  int code = -1;
  std::string out, err;
};

std::string quote(const std::string& s) { return "'" + s + "'"; }

// Runs tensorhap-build with `args` (already quoted where needed), capturing stdout and stderr.
Outcome run(const std::string& args, const fs::path& dir) {
  const fs::path err = dir / "stderr.txt";
  const std::string cmd = quote(kTool) + " " + args + " 2>" + quote(err.string());
  Outcome r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.err = fixtures::read_text(err);
  return r;
}

std::string describe(const Outcome& r) {
  return "exit " + std::to_string(r.code) + "\nstdout:\n" + r.out + "\nstderr:\n" + r.err;
}

// All numbers in `s` (loosely: anything strtod accepts after a separator).
std::vector<double> numbers_in(const std::string& s) {
  std::vector<double> v;
  const std::regex re("-?[0-9]+(\\.[0-9]*)?([eE][-+]?[0-9]+)?");
  for (std::sregex_iterator it(s.begin(), s.end(), re), end; it != end; ++it) v.push_back(std::stod(it->str()));
  return v;
}

class Cli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ASSERT_TRUE(fs::exists(kTool)) << kTool << " is not built";
    dir_ = new fs::path(fixtures::temp_dir("cli"));
    // An 8 cm bar resting on its bottom face (z = 0).
    fixtures::write_medit(*dir_ / "bar.mesh", fixtures::box_mesh(kNx, kNy, kNz, 0.08, 0.02, 0.02, 0.2, 4));
    fixtures::write_text(*dir_ / "bar.toml",
                         "name = \"bar\"\n[mesh]\nfile = \"bar.mesh\"\nunit = \"m\"\n"
                         "[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n"
                         "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1, 1, 1e-6] }\n"
                         "[storage]\nthreshold = 0.0\n");
    bank_ = new fs::path(*dir_ / "bar.bank");
    build_ = new Outcome(
        run("build " + quote((*dir_ / "bar.toml").string()) + " -o " + quote(bank_->string()) + " -q", *dir_));
  }
  static void TearDownTestSuite() {
    delete build_;
    delete bank_;
    fs::remove_all(*dir_);
    delete dir_;
  }
  static fs::path* dir_;
  static fs::path* bank_;
  static Outcome* build_;
};
fs::path* Cli::dir_ = nullptr;
fs::path* Cli::bank_ = nullptr;
Outcome* Cli::build_ = nullptr;

TEST_F(Cli, BuildWritesTheBankAndReportsBlocksAndError) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  ASSERT_TRUE(fs::exists(*bank_));
  const bank::Bank b = bank::Bank::open(*bank_);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(build_->out, m, std::regex("\n  blocks +([0-9]+) of ([0-9]+) kept"))) << build_->out;
  EXPECT_EQ(std::stoull(m[1]), b.header().num_blocks);
  EXPECT_EQ(std::stoull(m[2]), b.header().num_blocks_unpruned);
  ASSERT_TRUE(std::regex_search(build_->out, m,
                                std::regex("\n  error +on ([0-9]+) sampled contacts[^\n]*"
                                           "displacement max ([0-9.e+-]+)%")))
      << build_->out;
  EXPECT_EQ(std::stoi(m[1]), 6);    // check.samples default
  EXPECT_EQ(std::stod(m[2]), 0.0);  // threshold 0, float64: nothing lost
  EXPECT_EQ(build_->out.rfind("bank " + bank_->string() + "\n", 0), 0u) << build_->out;
  // No temporary left next to the bank.
  for (const auto& e : fs::directory_iterator(*dir_))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

TEST_F(Cli, InfoAndInfoJson) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  const bank::Bank b = bank::Bank::open(*bank_);
  const Outcome text = run("info " + quote(bank_->string()), *dir_);
  ASSERT_EQ(text.code, 0) << describe(text);
  EXPECT_NE(text.out.find("checksum ok"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("candidates   " + std::to_string(b.header().num_candidates) + "\n"), std::string::npos)
      << text.out;
  EXPECT_NE(text.out.find("blocks       " + std::to_string(b.header().num_blocks) + " kept of"), std::string::npos)
      << text.out;

  const Outcome json = run("info --json " + quote(bank_->string()), *dir_);
  ASSERT_EQ(json.code, 0) << describe(json);
  EXPECT_EQ(json.out.front(), '{');
  EXPECT_NE(json.out.find("\"candidates\": " + std::to_string(b.header().num_candidates) + ","), std::string::npos)
      << json.out;
  EXPECT_NE(json.out.find("\"blocks\": " + std::to_string(b.header().num_blocks) + ","), std::string::npos) << json.out;
  EXPECT_NE(json.out.find("\"precision\": \"float64\""), std::string::npos) << json.out;
  EXPECT_NE(json.out.find("\"mesh_nodes\": " + std::to_string((kNx + 1) * (kNy + 1) * (kNz + 1))), std::string::npos)
      << json.out;
  EXPECT_NE(json.out.find("\"tool\": \"tensorhap-build\""), std::string::npos) << json.out;  // provenance inside
}

TEST_F(Cli, CheckPassesAnUnprunedBankAndFailsAPrunedOne) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  const Outcome ok = run("check " + quote(bank_->string()) + " --tolerance 1e-9", *dir_);
  EXPECT_EQ(ok.code, 0) << describe(ok);
  EXPECT_NE(ok.out.find("(within tolerance)"), std::string::npos) << ok.out;

  const fs::path pruned = *dir_ / "pruned.bank";
  const Outcome b = run(
      "build " + quote((*dir_ / "bar.toml").string()) + " -o " + quote(pruned.string()) + " -q --threshold 0.2", *dir_);
  ASSERT_EQ(b.code, 0) << describe(b);
  const Outcome bad = run("check " + quote(pruned.string()) + " --tolerance 1e-9 --json", *dir_);
  EXPECT_EQ(bad.code, 1) << describe(bad);
  EXPECT_NE(bad.out.find("\"pass\": false"), std::string::npos) << bad.out;
}

TEST_F(Cli, QueryPrintsTheBankResponse) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  const std::uint32_t a = box_node(kNx, kNy, kNx, 1, kNz), c = box_node(kNx, kNy, kNx - 1, 1, kNz);
  const Outcome q = run("query " + quote(bank_->string()) + " --node " + std::to_string(a) + " --disp 0.001,0,-0.002" +
                            " --node " + std::to_string(c) + " --disp 0,0,-0.002",
                        *dir_);
  ASSERT_EQ(q.code, 0) << describe(q);
  const bank::Bank b = bank::Bank::open(*bank_);
  const Response want = bank_response(
      BankRef::of(b), ContactSet{{a, c}, {Eigen::Vector3d(0.001, 0, -0.002), Eigen::Vector3d(0, 0, -0.002)}}, false);
  // Each contact line: {"node": N, "file_id": ..., "disp_m": [...], "force_n": [fx, fy, fz]}
  const std::regex line("\\{\"node\": ([0-9]+),[^\n]*\"force_n\": \\[([^\\]]*)\\]");
  std::vector<std::pair<std::uint32_t, std::vector<double>>> got;
  for (std::sregex_iterator it(q.out.begin(), q.out.end(), line), end; it != end; ++it)
    got.emplace_back(static_cast<std::uint32_t>(std::stoul((*it)[1])), numbers_in((*it)[2]));
  ASSERT_EQ(got.size(), 2u) << q.out;
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(got[i].first, i == 0 ? a : c);
    ASSERT_EQ(got[i].second.size(), 3u) << q.out;
    const Eigen::Vector3d f(got[i].second[0], got[i].second[1], got[i].second[2]);
    EXPECT_LE((f - want.force_n[i]).norm(), 1e-8 * want.force_n[i].norm()) << q.out;
    EXPECT_GT(want.force_n[i].norm(), 0.0);
  }
  // The tool feels the opposite of the total.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(q.out, m, std::regex("\"reaction_on_tool_n\": \\[([^\\]]*)\\]"))) << q.out;
  const auto r = numbers_in(m[1]);
  ASSERT_EQ(r.size(), 3u);
  const Eigen::Vector3d total = want.force_n[0] + want.force_n[1];
  EXPECT_LE((Eigen::Vector3d(r[0], r[1], r[2]) + total).norm(), 1e-8 * total.norm()) << q.out;
}

TEST_F(Cli, QueryOfANodeThatIsNotACandidate) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  for (const std::uint32_t n : {box_node(kNx, kNy, 3, 1, 1) /* interior */, box_node(kNx, kNy, 3, 1, 0) /* fixed */,
                                std::uint32_t{5000} /* beyond the mesh */}) {
    const Outcome q =
        run("query " + quote(bank_->string()) + " --node " + std::to_string(n) + " --disp 0,0,0.001", *dir_);
    EXPECT_EQ(q.code, 2) << describe(q);
    EXPECT_NE(q.err.find("node " + std::to_string(n) + " is not a contact candidate"), std::string::npos) << q.err;
    EXPECT_EQ(q.err.find('\n'), q.err.size() - 1) << "one line: " << q.err;
    EXPECT_TRUE(q.out.empty()) << q.out;
  }
}

TEST_F(Cli, BadSceneWritesNothingAndLeavesAnExistingBankUntouched) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  const fs::path bad = *dir_ / "bad.toml";
  fixtures::write_text(bad,
                       "[mesh]\nfile = \"bar.mesh\"\nunit = \"m\"\n[material]\nyoungs_pa = 3000.0\npoisson = 0.3\n"
                       "[[fixed]]\nbox = { min = [-1, -1, -1], max = [1e-6, 1, 1] }\n[storage]\nthreshhold = 0.0\n");
  const fs::path fresh = *dir_ / "fresh.bank";
  const Outcome r = run("build " + quote(bad.string()) + " -o " + quote(fresh.string()) + " -q", *dir_);
  EXPECT_EQ(r.code, 2) << describe(r);
  EXPECT_NE(r.err.find(bad.string() + ":10: unknown key 'storage.threshhold'"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line: " << r.err;
  EXPECT_FALSE(fs::exists(fresh));

  const std::string before = fixtures::read_text(*bank_);
  const auto mtime = fs::last_write_time(*bank_);
  const Outcome over = run("build " + quote(bad.string()) + " -o " + quote(bank_->string()) + " -q", *dir_);
  EXPECT_EQ(over.code, 2) << describe(over);
  EXPECT_EQ(fixtures::read_text(*bank_), before);
  EXPECT_EQ(fs::last_write_time(*bank_), mtime);
  for (const auto& e : fs::directory_iterator(*dir_))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

TEST_F(Cli, TruncatedBankIsRefusedNamingTheFile) {
  ASSERT_EQ(build_->code, 0) << describe(*build_);
  const std::string bytes = fixtures::read_text(*bank_);
  const fs::path cut = *dir_ / "cut.bank";
  fixtures::write_text(cut, bytes.substr(0, bytes.size() / 2));
  const Outcome r = run("info " + quote(cut.string()), *dir_);
  EXPECT_EQ(r.code, 2) << describe(r);
  EXPECT_EQ(r.err.rfind("error: " + cut.string() + ": ", 0), 0u) << r.err;
  EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line: " << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
}

}  // namespace
}  // namespace tensorhap::builder
