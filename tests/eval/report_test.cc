// facecast::eval::Report: figures in order, verdicts against bounds, the text and JSON printers.
#include "facecast/eval/report.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

namespace facecast::eval {
namespace {

TEST(EvalReport, KeepsOrderReplacesKeysAndJudgesBounds) {
  Report report("demo");
  report.Add("a_mm", 1.5, "mm", "first");
  report.AddAtMost("b_kbit_per_s", 310, 315, "kbit/s", "rate");
  report.AddAtLeast("c_db", 30, 31, "dB", "psnr");
  report.Add("a_mm", 2.5, "mm", "first again");
  ASSERT_EQ(report.figures().size(), 3u);
  EXPECT_EQ(report.figures()[0].key, "a_mm");
  EXPECT_EQ(report.Value("a_mm"), 2.5);
  EXPECT_EQ(report.Find("b_kbit_per_s")->verdict, Verdict::kPass);
  EXPECT_EQ(report.Find("c_db")->verdict, Verdict::kFail);
  EXPECT_FALSE(report.AllPassed());
  EXPECT_TRUE(std::isnan(report.Value("missing")));
  EXPECT_EQ(report.Find("missing"), nullptr);
}

TEST(EvalReport, NanFailsEveryBound) {
  Report report("nan");
  report.AddAtMost("x", std::nan(""), 1, "", "x");
  report.AddAtLeast("y", std::nan(""), 1, "", "y");
  EXPECT_EQ(report.Find("x")->verdict, Verdict::kFail);
  EXPECT_EQ(report.Find("y")->verdict, Verdict::kFail);
}

TEST(EvalReport, JsonHasOneKeyPerFigureNullForNanAndEscapes) {
  Report report("a \"quoted\"\nname");
  report.Add("x_mm", 0.25, "mm", "x");
  report.Add("y", std::nan(""), "", "y");
  report.AddAtMost("z", 1, 2, "", "z");
  report.Note("tab\there");
  EXPECT_EQ(report.Json(),
            "{\"evaluation\":\"a \\\"quoted\\\"\\u000aname\",\"x_mm\":0.25,\"y\":null,\"z\":1,"
            "\"targets_met\":true,\"notes\":[\"tab\\u0009here\"]}");
}

TEST(EvalReport, TextAlignsLabelsAndMarksVerdicts) {
  Report report("chain");
  report.Add("a", 0.001234, "mm", "short");
  report.AddAtMost("b", 320, 315, "kbit/s", "a longer label");
  const std::string text = report.Text();
  EXPECT_NE(text.find("chain:\n"), std::string::npos);
  EXPECT_NE(text.find("  short           0.00123 mm\n"), std::string::npos) << text;
  EXPECT_NE(text.find("  a longer label  320.0 kbit/s   (<= 315 kbit/s)  FAIL\n"),
            std::string::npos)
      << text;
}

TEST(EvalReport, JsonNumbersRoundTrip) {
  EXPECT_EQ(JsonNumber(0.1), "0.1");
  EXPECT_EQ(JsonNumber(-3), "-3");
  EXPECT_EQ(JsonNumber(INFINITY), "null");
  EXPECT_EQ(std::stod(JsonNumber(1.0 / 3)), std::stod("0.3333333333"));
}

}  // namespace
}  // namespace facecast::eval
