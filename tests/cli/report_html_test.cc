// The HTML report (client/cli/report_html.h) rendered from hand-made data, in
// process: the document shape, the three charts, escaping, no network.
#include "client/cli/report_html.h"

#include <gtest/gtest.h>

#include <string>

namespace handclasp::cli {
namespace {

ReportData Sample() {
  ReportData d;
  d.cell = "c1<b>";
  d.cell_display_name = "Line 3 & welding";
  d.robot1 = {"R1 left", "IRB 6700", "floor"};
  d.robot2 = {"R2 right", "IRB 4600", "wall"};
  d.generated_time_text = "2026-05-01T14:00:00+02:00";
  d.utc_offset_s = 7200;
  d.reference_version = 2;
  d.reference_is_active = true;
  d.reference_summary = {{"t (mm)", "1500.000, 20.000, 600.000"}};
  const double t0 = 1777636800;  // 2026-05-01T12:00:00Z
  const char* states[] = {"SUPERSEDED", "ACTIVE", "REJECTED", "CANDIDATE"};
  for (int i = 0; i < 4; ++i) {
    ReportVersion v;
    v.version = i + 1;
    v.state = states[i];
    v.create_time_s = t0 + 3600.0 * i;
    v.create_time_text = "t" + std::to_string(i);
    v.delta_translation_mm = i == 1 ? 0 : 0.4 * (i + 1);
    v.delta_rotation_deg = i == 1 ? 0 : 0.01 * (i + 1);
    v.rms_mm = 0.3;
    v.points_used = 12;
    if (i == 2) v.rejection_reason = "bad <i>tool</i>";
    d.versions.push_back(v);
  }
  d.events.push_back({1, 1, 0, t0 + 60, "e1", "alice", "first"});
  d.events.push_back({2, 2, 1, t0 + 3660, "e2", "bob", "<script>alert(1)</script>"});
  d.has_latest = true;
  ReportLatest& l = d.latest;
  l.version = 4;
  l.state = "CANDIDATE";
  l.translation_mm[0] = 1500;
  l.translation_mm[1] = 20;
  l.translation_mm[2] = 600;
  l.rms_mm = 0.3;
  l.max_residual_mm = 2.5;
  l.robust_threshold_mm = 1.2;
  for (int i = 0; i < 6; ++i) {
    const std::string id = std::to_string(i + 1);
    l.residuals.push_back({id, i == 3 ? 2.5 : 0.2 + 0.05 * i, i == 3});
    ReportPoint p;
    p.id = id;
    p.b1_mm[0] = 800 + 50.0 * i;
    p.b1_mm[1] = -200 + 80.0 * i;
    p.b1_mm[2] = 300 + 30.0 * i;
    p.outlier = i == 3;
    l.points.push_back(p);
  }
  l.has_uncertainty = true;
  l.translation_ci95_mm[0] = 0.5;
  l.rotation_ci95_deg = 0.02;
  l.warnings = {"point 4 is an outlier"};
  return d;
}

size_t Count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(ReportHtml, IsOneDocumentWithTheThreeCharts) {
  const std::string html = RenderReportHtml(Sample());
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_NE(html.find("</html>"), std::string::npos);
  EXPECT_NE(html.find("<svg id=\"timeline\""), std::string::npos);
  EXPECT_NE(html.find("<svg id=\"residuals\""), std::string::npos);
  EXPECT_NE(html.find("<svg id=\"layout\""), std::string::npos);
  EXPECT_EQ(Count(html, "<svg"), Count(html, "</svg>"));
  // Every version has a marker group in both panels, every event a line.
  EXPECT_EQ(Count(html, "class=\"version\""), 8u);
  EXPECT_EQ(Count(html, "class=\"event\""), 2u);
  EXPECT_NE(html.find("data-version=\"3\""), std::string::npos);
  EXPECT_NE(html.find("class=\"bar outlier\""), std::string::npos);
  EXPECT_NE(html.find("class=\"threshold-line\""), std::string::npos);
  EXPECT_NE(html.find("R2 base"), std::string::npos);
  // Hour ticks, labelled in local time (UTC+2): 14:00 is the first version.
  EXPECT_NE(html.find(">14:00<"), std::string::npos);
}

TEST(ReportHtml, EscapesEveryString) {
  const std::string html = RenderReportHtml(Sample());
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_NE(html.find("&lt;script&gt;alert(1)&lt;/script&gt;"), std::string::npos);
  EXPECT_EQ(html.find("c1<b>"), std::string::npos);
  EXPECT_NE(html.find("c1&lt;b&gt;"), std::string::npos);
  EXPECT_NE(html.find("Line 3 &amp; welding"), std::string::npos);
  EXPECT_EQ(html.find("<i>tool"), std::string::npos);
  EXPECT_EQ(HtmlEscape("a\"b'c\x01"), "a&quot;b&#39;c");
}

TEST(ReportHtml, HasNoNetworkReferences) {
  const std::string html = RenderReportHtml(Sample());
  EXPECT_EQ(html.find("http://"), std::string::npos);
  EXPECT_EQ(html.find("https://"), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_EQ(html.find("url("), std::string::npos);
}

TEST(ReportHtml, RendersAnEmptyCell) {
  ReportData d;
  d.cell = "empty";
  const std::string html = RenderReportHtml(d);
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_NE(html.find("<svg id=\"timeline\""), std::string::npos);
  EXPECT_NE(html.find("no calibrations yet"), std::string::npos);
  EXPECT_EQ(html.find("nan"), std::string::npos);
}

}  // namespace
}  // namespace handclasp::cli
