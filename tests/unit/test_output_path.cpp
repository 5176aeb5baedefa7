// Output paths (common/image/output_path.h): folders made before the work, bad paths refused by name,
// and an image that cannot be written where asked kept elsewhere, the message saying where.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "common/image/output_path.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
namespace fs = std::filesystem;

namespace {

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(OutputPath, MissingFoldersAreMadeAndBadPathsRefusedByName) {
  const fs::path dir = test::temp_dir("output_path");
  const std::string deep = (dir / "a" / "b" / "c.exr").string();
  prepare_output_path(deep, 1000);
  check_output_extension(deep, ".exr");
  check_output_extension((dir / "C.EXR").string(), ".exr");
  EXPECT_NE(error_of([&] { check_output_extension((dir / "c.0001").string(), ".exr"); }).find("not a .exr file name"),
            std::string::npos);
  EXPECT_TRUE(fs::is_directory(dir / "a" / "b"));
  EXPECT_TRUE(fs::is_empty(dir / "a" / "b")) << "the write check leaves nothing behind";
  std::ofstream(dir / "file") << "x";
  const std::string under_file = (dir / "file" / "c.exr").string();
  EXPECT_NE(error_of([&] { prepare_output_path(under_file, 1); }).find((dir / "file").string() + " is not a folder"),
            std::string::npos);
  EXPECT_NE(error_of([&] { prepare_output_path(dir.string(), 1); }).find("is a folder, not a file name"),
            std::string::npos);
  // /proc takes no new entries, for root too.
  EXPECT_NE(error_of([] {
              prepare_output_path("/proc/envgrid-none/c.exr", 1);
            }).find("cannot create folder /proc/envgrid-none"),
            std::string::npos);
  EXPECT_NE(error_of([] { prepare_output_path("/proc/self/c.exr", 1); }).find("is not writable"), std::string::npos);
  // More than the folder has free.
  const std::string huge = error_of([&] { prepare_output_path(deep, uint64_t(1) << 62); });
  EXPECT_NE(huge.find("bytes free"), std::string::npos) << huge;
}

TEST(OutputPath, AnImageThatCannotBeWrittenIsKeptAndTheMessageSaysWhere) {
  const fs::path dir = test::temp_dir("output_keep");
  const fs::path cwd = fs::current_path();
  fs::current_path(dir);
  const std::string asked = (dir / "gone" / "shot.exr").string();
  auto write = [&](const std::string& p) {
    std::ofstream f(p, std::ios::binary);
    if (!f) throw std::runtime_error(p + ": cannot open for writing");
    f << "image";
  };
  const std::string message = error_of([&] { write_or_keep(asked, write); });
  fs::current_path(cwd);
  EXPECT_NE(message.find(asked + ": cannot open for writing"), std::string::npos) << message;
  const fs::path kept = dir / "envgrid-unsaved-shot.exr";
  EXPECT_NE(message.find("kept at " + kept.string()), std::string::npos) << message;
  std::ifstream in(kept);
  std::string body;
  in >> body;
  EXPECT_EQ(body, "image");
  // Written where asked when it can be: no message, no fallback.
  fs::create_directories(dir / "here");
  EXPECT_EQ(error_of([&] { write_or_keep((dir / "here" / "a.exr").string(), write); }), "");
  EXPECT_TRUE(fs::exists(dir / "here" / "a.exr"));
}
