// common/util/atomic_file.h: the file holds the new contents whole, no temporary file stays
// behind, and a failure names the file.
#include "common/util/atomic_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace cotrain {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(WriteFileAtomically, ReplacesTheContentsWholeAndLeavesNoTemporaryFile) {
  const fs::path dir = fs::temp_directory_path() / ("atomic_file_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path file = dir / "f";
  ASSERT_TRUE(WriteFileAtomically(file.string(), "first, a longer line\n").ok());
  EXPECT_EQ(Slurp(file), "first, a longer line\n");
  ASSERT_TRUE(WriteFileAtomically(file.string(), std::string("a\0b", 3)).ok());
  EXPECT_EQ(Slurp(file), std::string("a\0b", 3));
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir)) entries += e.is_regular_file() ? 1 : 0;
  EXPECT_EQ(entries, 1);
  fs::remove_all(dir);
}

TEST(WriteFileAtomically, AMissingDirectoryIsAnErrorNamingTheFile) {
  const std::string file = "/nonexistent-dir-of-cotrain/x";
  const Status st = WriteFileAtomically(file, "x");
  EXPECT_EQ(st.code(), StatusCode::kInternal);
  EXPECT_NE(st.message().find(file), std::string::npos) << st.message();
}

}  // namespace
}  // namespace cotrain
