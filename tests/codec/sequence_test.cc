// Tests of sequence folders: SequenceWriter/SequenceReader round trip and rejection of
// corrupted manifests, path-traversal file names and images of the wrong size.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "facecast/capture/procedural_head.h"
#include "facecast/codec/sequence.h"

namespace facecast {
namespace {

namespace fs = std::filesystem;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}
void ReplaceAll(std::string* text, const std::string& from, const std::string& to) {
  for (size_t at = text->find(from); at != std::string::npos; at = text->find(from, at + to.size()))
    text->replace(at, from.size(), to);
}

class CaptureSequence : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "facecast_sequence_XXXXXX").string();
    ASSERT_NE(mkdtemp(pattern.data()), nullptr);
    root_ = pattern;
    options_.map.width = 16;
    options_.map.height = 16;
    options_.texture_width = 32;
    options_.texture_height = 32;
    info_.map = options_.map;
    info_.range_mm = options_.range_mm;
    info_.texture_width = 32;
    info_.texture_height = 32;
    info_.source = "procedural head seed 1";
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(root_, ignored);
  }

  // Writes `frames` frames (with ground truth) into root_/name and returns the folder.
  std::string WriteSequence(const std::string& name, int frames) {
    const std::string folder = (root_ / name).string();
    Result<SequenceWriter> writer = SequenceWriter::Create(folder, info_);
    EXPECT_TRUE(writer.ok()) << writer.status().message();
    if (!writer.ok()) return folder;
    const ProceduralHead head(options_);
    for (int k = 0; k < frames; ++k) {
      DisplacementMap truth;
      const EllipsoidFrame frame = head.Frame(static_cast<uint32_t>(k), &truth);
      EXPECT_TRUE(writer->Append(frame, &truth).ok());
    }
    EXPECT_TRUE(writer->Finish().ok());
    return folder;
  }

  fs::path root_;
  ProceduralHeadOptions options_;
  SequenceInfo info_;
};

TEST_F(CaptureSequence, RoundTrip) {
  const std::string folder = WriteSequence("seq", 3);
  Result<SequenceReader> reader = SequenceReader::Open(folder);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  ASSERT_EQ(reader->frame_count(), 3);
  const SequenceInfo& info = reader->info();
  EXPECT_EQ(info.map.width, 16);
  EXPECT_EQ(info.map.height, 16);
  EXPECT_EQ(info.map.theta_min, info_.map.theta_min);
  EXPECT_EQ(info.map.phi_max, info_.map.phi_max);
  EXPECT_EQ(info.map.alpha, info_.map.alpha);
  EXPECT_EQ(info.range_mm, info_.range_mm);
  EXPECT_EQ(info.texture_width, 32);
  EXPECT_EQ(info.texture_height, 32);
  EXPECT_EQ(info.frame_rate_num, 25);
  EXPECT_EQ(info.frame_rate_den, 1);
  EXPECT_EQ(info.source, "procedural head seed 1");

  const ProceduralHead head(options_);
  for (int k = 0; k < 3; ++k) {
    DisplacementMap truth;
    const EllipsoidFrame expected = head.Frame(static_cast<uint32_t>(k), &truth);
    Result<EllipsoidFrame> frame = reader->ReadFrame(k);
    ASSERT_TRUE(frame.ok()) << frame.status().message();
    EXPECT_EQ(frame->displacement.pixels, expected.displacement.pixels) << "frame " << k;
    EXPECT_EQ(frame->texture.pixels, expected.texture.pixels) << "frame " << k;
    EXPECT_EQ(frame->ellipsoid.centre, expected.ellipsoid.centre);
    EXPECT_EQ(frame->ellipsoid.axis1, expected.ellipsoid.axis1);
    EXPECT_EQ(frame->ellipsoid.axis2, expected.ellipsoid.axis2);
    EXPECT_EQ(frame->ellipsoid.axis3, expected.ellipsoid.axis3);
    EXPECT_EQ(frame->pose.rotation, expected.pose.rotation);
    EXPECT_EQ(frame->pose.translation_mm, expected.pose.translation_mm);
    EXPECT_EQ(frame->timestamp_us, expected.timestamp_us);
    EXPECT_EQ(frame->index, expected.index);
    Result<DisplacementMap> read_truth = reader->ReadGroundTruth(k);
    ASSERT_TRUE(read_truth.ok()) << read_truth.status().message();
    EXPECT_EQ(read_truth->mask, truth.mask);
    for (size_t i = 0; i < truth.distance_mm.size(); ++i)
      if (truth.mask[i]) {
        EXPECT_NEAR(read_truth->distance_mm[i], truth.distance_mm[i], 1e-4 * truth.distance_mm[i]);
      }
  }
  EXPECT_FALSE(reader->ReadFrame(3).ok());
  EXPECT_FALSE(reader->ReadFrame(-1).ok());
  EXPECT_FALSE(reader->ReadGroundTruth(3).ok());
}

TEST_F(CaptureSequence, FramesAfterFinishAreNotListedAndNoTruthIsAnError) {
  const std::string folder = (root_ / "partial").string();
  Result<SequenceWriter> writer = SequenceWriter::Create(folder, info_);
  ASSERT_TRUE(writer.ok());
  const ProceduralHead head(options_);
  ASSERT_TRUE(writer->Append(head.Frame(0), nullptr).ok());
  ASSERT_TRUE(writer->Finish().ok());
  ASSERT_TRUE(writer->Append(head.Frame(1), nullptr).ok());
  Result<SequenceReader> reader = SequenceReader::Open(folder);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  EXPECT_EQ(reader->frame_count(), 1);
  const Result<DisplacementMap> truth = reader->ReadGroundTruth(0);
  EXPECT_FALSE(truth.ok());
  EXPECT_NE(truth.status().message().find("ground truth"), std::string::npos);
  EXPECT_FALSE(fs::exists(fs::path(folder) / "sequence.txt.tmp"));
}

TEST_F(CaptureSequence, CreateRefusesAFolderThatHoldsAManifest) {
  // sequence.h: "Creates `folder` (and parents) and remembers `info`. Fails if it holds a
  // manifest." Overwriting an existing sequence silently would mix frames of two captures.
  const std::string folder = WriteSequence("existing", 1);
  ASSERT_TRUE(fs::exists(fs::path(folder) / "sequence.txt"));
  Result<SequenceWriter> writer = SequenceWriter::Create(folder, info_);
  EXPECT_FALSE(writer.ok()) << "SequenceWriter::Create accepted a folder with a manifest";
}

TEST_F(CaptureSequence, CreateRejectsInvalidGeometry) {
  SequenceInfo bad = info_;
  bad.map.width = 1;
  EXPECT_FALSE(SequenceWriter::Create((root_ / "bad").string(), bad).ok());
}

TEST_F(CaptureSequence, OpenRejectsMissingFolderAndCorruptedManifest) {
  const Result<SequenceReader> missing = SequenceReader::Open((root_ / "nowhere").string());
  EXPECT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kIoError);
  EXPECT_NE(missing.status().message().find("not a sequence folder"), std::string::npos);

  const std::string folder = WriteSequence("corrupt", 2);
  const fs::path manifest = fs::path(folder) / "sequence.txt";
  const std::string original = ReadText(manifest);

  WriteText(manifest, "this is { not a manifest ::: ");
  Result<SequenceReader> r = SequenceReader::Open(folder);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidData);
  EXPECT_NE(r.status().message().find("malformed manifest"), std::string::npos);

  // Cut in the middle of a frame entry.
  WriteText(manifest, original.substr(0, original.size() * 2 / 3));
  EXPECT_FALSE(SequenceReader::Open(folder).ok());

  // Binary garbage.
  WriteText(manifest, std::string("\x00\xff\x13\x37garbage\x01", 12));
  EXPECT_FALSE(SequenceReader::Open(folder).ok());

  // Unknown format version.
  std::string text = original;
  ReplaceAll(&text, "format_version: 1", "format_version: 7");
  WriteText(manifest, text);
  r = SequenceReader::Open(folder);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kUnsupported);
  EXPECT_NE(r.status().message().find("version 7"), std::string::npos);

  // Absurd map dimensions.
  text = original;
  ReplaceAll(&text, "width: 16", "width: 100000");
  WriteText(manifest, text);
  r = SequenceReader::Open(folder);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("100000"), std::string::npos) << r.status().message();

  // Zero frame rate.
  text = original;
  ReplaceAll(&text, "num: 25", "num: 0");
  WriteText(manifest, text);
  r = SequenceReader::Open(folder);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("frame rate"), std::string::npos) << r.status().message();

  // Degenerate ellipsoid in a frame header.
  const std::string degenerate =
      std::regex_replace(original, std::regex("axis1 \\{[^}]*\\}"), "axis1 { }");
  ASSERT_NE(degenerate, original);
  WriteText(manifest, degenerate);
  r = SequenceReader::Open(folder);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("ellipsoid"), std::string::npos) << r.status().message();

  // Range outside the packing's limits.
  text = original;
  ReplaceAll(&text, "range_mm: 450", "range_mm: 0");
  WriteText(manifest, text);
  EXPECT_FALSE(SequenceReader::Open(folder).ok());

  // The untouched manifest still reads.
  WriteText(manifest, original);
  EXPECT_TRUE(SequenceReader::Open(folder).ok());
}

TEST_F(CaptureSequence, OpenRejectsPathTraversalNames) {
  const std::string folder = WriteSequence("traversal", 1);
  const fs::path manifest = fs::path(folder) / "sequence.txt";
  const std::string original = ReadText(manifest);
  ASSERT_NE(original.find("\"displacement_000000.png\""), std::string::npos) << original;
  for (const auto& [from, to] : std::initializer_list<std::pair<std::string, std::string>>{
           {"\"displacement_000000.png\"", "\"../displacement_000000.png\""},
           {"\"texture_000000.png\"", "\"/etc/passwd\""},
           {"\"truth_000000.pfm\"", "\"sub/../../truth_000000.pfm\""},
           {"\"texture_000000.png\"", "\"..\""}}) {
    std::string text = original;
    ReplaceAll(&text, from, to);
    ASSERT_NE(text, original);
    WriteText(manifest, text);
    const Result<SequenceReader> r = SequenceReader::Open(folder);
    ASSERT_FALSE(r.ok()) << to;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidData);
    EXPECT_NE(r.status().message().find("plain names"), std::string::npos) << r.status().message();
  }
}

TEST_F(CaptureSequence, ReadFrameRejectsImagesOfTheWrongSize) {
  const std::string folder = WriteSequence("sizes", 1);
  Result<SequenceReader> reader = SequenceReader::Open(folder);
  ASSERT_TRUE(reader.ok());
  ASSERT_TRUE(reader->ReadFrame(0).ok());

  // Texture of another size.
  ASSERT_TRUE(WritePng(folder + "/texture_000000.png", ImageRgb8(31, 32)).ok());
  Result<EllipsoidFrame> frame = reader->ReadFrame(0);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.status().code(), StatusCode::kInvalidData);
  EXPECT_NE(frame.status().message().find("size does not match"), std::string::npos);
  ASSERT_TRUE(WritePng(folder + "/texture_000000.png", ImageRgb8(32, 32)).ok());
  EXPECT_TRUE(reader->ReadFrame(0).ok());

  // Displacement of another size.
  ASSERT_TRUE(WritePng(folder + "/displacement_000000.png", ImageRgb8(16, 17)).ok());
  frame = reader->ReadFrame(0);
  ASSERT_FALSE(frame.ok());
  EXPECT_NE(frame.status().message().find("size does not match"), std::string::npos);

  // Not an image at all.
  WriteText(fs::path(folder) / "displacement_000000.png", "not a png");
  frame = reader->ReadFrame(0);
  ASSERT_FALSE(frame.ok());
  EXPECT_EQ(frame.status().code(), StatusCode::kInvalidData);

  // Missing image.
  fs::remove(fs::path(folder) / "displacement_000000.png");
  EXPECT_FALSE(reader->ReadFrame(0).ok());

  // Ground truth of another size and a truncated one.
  ASSERT_TRUE(WritePfm(folder + "/truth_000000.pfm", 8, 8, std::vector<float>(64, 1.f)).ok());
  Result<DisplacementMap> truth = reader->ReadGroundTruth(0);
  ASSERT_FALSE(truth.ok());
  EXPECT_NE(truth.status().message().find("size does not match"), std::string::npos);
  WriteText(fs::path(folder) / "truth_000000.pfm", "Pf\n16 16\n-1.0\nabc");
  truth = reader->ReadGroundTruth(0);
  ASSERT_FALSE(truth.ok());
  EXPECT_NE(truth.status().message().find("truncated"), std::string::npos);
  WriteText(fs::path(folder) / "truth_000000.pfm", "Pf\n100000 100000\n-1.0\n");
  truth = reader->ReadGroundTruth(0);
  ASSERT_FALSE(truth.ok());
  EXPECT_EQ(truth.status().code(), StatusCode::kInvalidData);
}

TEST(CaptureImageFiles, PngAndPfmRoundTrip) {
  std::string pattern = (fs::temp_directory_path() / "facecast_png_XXXXXX").string();
  ASSERT_NE(mkdtemp(pattern.data()), nullptr);
  const fs::path dir = pattern;
  ImageRgb8 image(7, 5);
  for (size_t k = 0; k < image.pixels.size(); ++k) image.pixels[k] = static_cast<uint8_t>(k * 37);
  ASSERT_TRUE(WritePng((dir / "a.png").string(), image).ok());
  Result<ImageRgb8> back = ReadPng((dir / "a.png").string());
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->width, 7);
  EXPECT_EQ(back->height, 5);
  EXPECT_EQ(back->pixels, image.pixels);
  EXPECT_FALSE(WritePng((dir / "empty.png").string(), ImageRgb8()).ok());

  std::vector<float> values(6 * 4);
  for (size_t k = 0; k < values.size(); ++k) values[k] = 0.25f * k;
  ASSERT_TRUE(WritePfm((dir / "a.pfm").string(), 6, 4, values).ok());
  int w = 0, h = 0;
  Result<std::vector<float>> read = ReadPfm((dir / "a.pfm").string(), &w, &h);
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(w, 6);
  EXPECT_EQ(h, 4);
  EXPECT_EQ(*read, values);
  std::error_code ignored;
  fs::remove_all(dir, ignored);
}

}  // namespace
}  // namespace facecast
