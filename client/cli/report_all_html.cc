// The plant page of `handclasp report --all` (report_all.h).
#include <algorithm>
#include <cstdio>
#include <string>
#include <tuple>
#include <vector>

#include "client/cli/report_all.h"
#include "client/cli/report_html.h"

namespace handclasp::cli {
namespace {

std::string N(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, value);
  return buf;
}

// "3 d 4 h", "5 h 12 min", "40 s": the age of a calibration.
std::string Age(double seconds) {
  const long s = static_cast<long>(seconds < 0 ? 0 : seconds);
  if (s >= 86400)
    return std::to_string(s / 86400) + " d " + std::to_string(s % 86400 / 3600) + " h";
  if (s >= 3600) return std::to_string(s / 3600) + " h " + std::to_string(s % 3600 / 60) + " min";
  if (s >= 60) return std::to_string(s / 60) + " min";
  return std::to_string(s) + " s";
}

const char* kStyle = R"(
body { font-family: sans-serif; margin: 2em; color: #222; }
h1 { font-size: 1.4em; }
table { border-collapse: collapse; width: 100%; }
th, td { border-bottom: 1px solid #ddd; padding: 0.4em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.a0 td.status { background: #f8d0d0; font-weight: bold; }
tr.a1 td.status { background: #fbe0c0; font-weight: bold; }
tr.a2 td.status { background: #fff3b0; }
tr.a3 td.status { background: #e4e4e4; }
tr.a4 td.status { background: #d8f0d8; }
.small { color: #666; font-size: 0.85em; }
)";

}  // namespace

int Attention(const PlantCell& c) {
  if (c.active_version == 0 && c.candidates_waiting > 0) return 0;
  if (c.latest_rejected) return 1;
  if (c.candidates_waiting > 0) return 2;
  if (c.active_version == 0) return 3;
  return 4;
}

std::string AttentionText(const PlantCell& c) {
  switch (Attention(c)) {
    case 0:
      return "nothing active, " + std::to_string(c.candidates_waiting) + " candidate(s) waiting";
    case 1:
      return "latest recalibration rejected";
    case 2:
      return std::to_string(c.candidates_waiting) + " candidate(s) waiting";
    case 3:
      return c.versions == 0 ? "never calibrated" : "nothing active";
    default:
      return "calibrated";
  }
}

void SortByAttention(std::vector<PlantCell>* cells) {
  std::stable_sort(cells->begin(), cells->end(), [](const PlantCell& a, const PlantCell& b) {
    return std::make_tuple(Attention(a), -a.active_age_s, a.cell) <
           std::make_tuple(Attention(b), -b.active_age_s, b.cell);
  });
}

std::string RenderPlantHtml(const std::vector<PlantCell>& cells, const std::string& generated_text,
                            const std::string& server) {
  int counts[5] = {0, 0, 0, 0, 0};
  for (const PlantCell& c : cells) ++counts[Attention(c)];
  std::string html = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n";
  html += "<title>handclasp plant report</title>\n<style>" + std::string(kStyle) +
          "</style></head>\n<body>\n";
  html += "<h1>handclasp: every cell, most urgent first</h1>\n";
  html += "<p class=\"small\">" + std::to_string(cells.size()) + " cell(s) from " +
          HtmlEscape(server) + ", generated " + HtmlEscape(generated_text) + ". " +
          std::to_string(counts[0] + counts[1]) + " need attention, " + std::to_string(counts[2]) +
          " have candidates waiting, " + std::to_string(counts[3]) + " are not calibrated, " +
          std::to_string(counts[4]) + " are calibrated.</p>\n";
  html +=
      "<table id=\"cells\">\n<tr><th>cell</th><th>status</th><th>active</th><th>age</th>"
      "<th>last change</th><th>candidates waiting</th><th>rejected</th></tr>\n";
  for (const PlantCell& c : cells) {
    html += "<tr class=\"a" + std::to_string(Attention(c)) + "\" data-cell=\"" +
            HtmlEscape(c.cell) + "\">";
    html += "<td><a href=\"" + HtmlEscape(c.report_href) + "\">" + HtmlEscape(c.cell) + "</a>";
    if (!c.display_name.empty()) {
      html += "<br><span class=\"small\">" + HtmlEscape(c.display_name) + "</span>";
    }
    html += "</td><td class=\"status\">" + HtmlEscape(AttentionText(c));
    if (c.latest_rejected && !c.latest_rejection_reason.empty()) {
      html += "<br><span class=\"small\">" + HtmlEscape(c.latest_rejection_reason) + "</span>";
    }
    if (!c.note.empty()) html += "<br><span class=\"small\">" + HtmlEscape(c.note) + "</span>";
    html += "</td>";
    if (c.active_version > 0) {
      html += "<td class=\"num\">v" + std::to_string(c.active_version) + "</td><td class=\"num\">" +
              Age(c.active_age_s) + "</td>";
      html += c.previous_active_version > 0
                  ? "<td>v" + std::to_string(c.previous_active_version) + " &#8594; v" +
                        std::to_string(c.active_version) + ": |&#916;t| " +
                        N(c.change_translation_mm, 3) + " mm, &#916;R " +
                        N(c.change_rotation_deg, 4) + " deg</td>"
                  : "<td>first activation</td>";
    } else {
      html += "<td class=\"num\">-</td><td class=\"num\">-</td><td>-</td>";
    }
    html += "<td class=\"num\">" + std::to_string(c.candidates_waiting) +
            "</td><td class=\"num\">" + std::to_string(c.rejected) + "</td></tr>\n";
  }
  html +=
      "</table>\n<p class=\"small\">Order: nothing active with a candidate waiting; latest "
      "recalibration rejected; candidates waiting; not calibrated; calibrated, oldest "
      "calibration first. Last change: the active version against the version active "
      "before it.</p>\n</body></html>\n";
  return html;
}

}  // namespace handclasp::cli
