#include "client/cli/report_html.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "client/cli/text_format.h"

namespace handclasp::cli {
namespace {

// Okabe-Ito colours: distinguishable with the common colour-vision deficits.
constexpr const char* kActive = "#009E73";
constexpr const char* kSuperseded = "#8c8c8c";
constexpr const char* kCandidate = "#0072B2";
constexpr const char* kRejected = "#D55E00";
constexpr const char* kOutlier = "#D55E00";
constexpr const char* kInlier = "#0072B2";
constexpr const char* kAxisColor[3] = {"#d62728", "#2ca02c", "#1f5fd6"};

std::string N(double v, int decimals = 1) { return Fixed(v, decimals); }

// A number for an axis label: no trailing zeros beyond what the step needs.
std::string TickLabel(double v, double step) {
  int decimals = 0;
  while (decimals < 6 && std::fabs(step * std::pow(10.0, decimals) -
                                   std::round(step * std::pow(10.0, decimals))) > 1e-6) {
    ++decimals;
  }
  return Fixed(v, decimals);
}

// A "nice" step (1, 2, 5 x 10^k) giving about `count` intervals over `span`.
double NiceStep(double span, int count) {
  if (!(span > 0) || !std::isfinite(span)) return 1;
  const double raw = span / count;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / magnitude;
  const double nice = f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10;
  return nice * magnitude;
}

std::vector<double> Ticks(double lo, double hi, double step) {
  std::vector<double> ticks;
  if (!(step > 0)) return ticks;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
    ticks.push_back(std::fabs(v) < step * 1e-9 ? 0.0 : v);
    if (ticks.size() > 200) break;
  }
  return ticks;
}

const char* StateColor(const std::string& state) {
  if (state == "ACTIVE") return kActive;
  if (state == "SUPERSEDED") return kSuperseded;
  if (state == "REJECTED") return kRejected;
  return kCandidate;
}

// The marker of a version at (x, y): shape and colour by state.
std::string Marker(const std::string& state, double x, double y) {
  char buf[512];
  if (state == "ACTIVE") {
    std::snprintf(buf, sizeof(buf),
                  "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"6.5\" fill=\"%s\" stroke=\"#004d38\" "
                  "stroke-width=\"1.5\"/>",
                  x, y, kActive);
  } else if (state == "SUPERSEDED") {
    std::snprintf(buf, sizeof(buf), "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"4.5\" fill=\"%s\"/>", x, y,
                  kSuperseded);
  } else if (state == "REJECTED") {
    std::snprintf(buf, sizeof(buf),
                  "<path d=\"M%.1f %.1fl9 9m0 -9l-9 9\" stroke=\"%s\" stroke-width=\"2.5\" "
                  "stroke-linecap=\"round\" fill=\"none\"/>",
                  x - 4.5, y - 4.5, kRejected);
  } else {
    std::snprintf(buf, sizeof(buf),
                  "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"4.5\" fill=\"#fff\" stroke=\"%s\" "
                  "stroke-width=\"2\"/>",
                  x, y, kCandidate);
  }
  return buf;
}

std::string Text(double x, double y, const std::string& escaped, const char* extra = "") {
  char buf[128];
  std::snprintf(buf, sizeof(buf), "<text x=\"%.1f\" y=\"%.1f\"%s>", x, y, extra);
  return std::string(buf) + escaped + "</text>";
}

std::string Line(double x1, double y1, double x2, double y2, const char* style) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" %s/>", x1,
                y1, x2, y2, style);
  return buf;
}

std::string FormatLocal(double unix_s, long offset_s, const char* format) {
  const std::time_t t = static_cast<std::time_t>(std::floor(unix_s)) + offset_s;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof(buf), format, &tm);
  return buf;
}

// --- timeline --------------------------------------------------------------

std::string Timeline(const ReportData& d) {
  constexpr double W = 1000, left = 74, right = 24, lanes_h = 40, panel_h = 150, gap = 34;
  const double plot_w = W - left - right;
  const double top1 = lanes_h + 8, top2 = top1 + panel_h + gap, bottom = top2 + panel_h;
  const double H = bottom + 52;

  double t0 = std::numeric_limits<double>::infinity(), t1 = -t0;
  double max_t = 0, max_r = 0;
  for (const auto& v : d.versions) {
    t0 = std::min(t0, v.create_time_s);
    t1 = std::max(t1, v.create_time_s);
    max_t = std::max(max_t, v.delta_translation_mm);
    max_r = std::max(max_r, v.delta_rotation_deg);
  }
  for (const auto& e : d.events) {
    t0 = std::min(t0, e.time_s);
    t1 = std::max(t1, e.time_s);
  }
  if (!std::isfinite(t0)) t0 = t1 = 0;
  if (t1 - t0 < 10) {
    const double mid = 0.5 * (t0 + t1);
    t0 = mid - 5;
    t1 = mid + 5;
  }
  const double pad = 0.04 * (t1 - t0);
  t0 -= pad;
  t1 += pad;
  auto X = [&](double t) { return left + (t - t0) / (t1 - t0) * plot_w; };

  std::string s;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "<svg id=\"timeline\" class=\"chart\" viewBox=\"0 0 %.0f %.0f\" role=\"img\" "
                "aria-label=\"calibration history timeline\">",
                W, H);
  s += buf;

  // Time ticks, aligned in local time.
  static const double kSteps[] = {
      1,    2,    5,     10,    15,    30,    60,     120,    300,     600,     900,     1800,
      3600, 7200, 10800, 21600, 43200, 86400, 172800, 604800, 1209600, 2592000, 7776000, 31536000};
  double step = kSteps[sizeof(kSteps) / sizeof(kSteps[0]) - 1];
  for (double candidate : kSteps) {
    if ((t1 - t0) / candidate <= 7) {
      step = candidate;
      break;
    }
  }
  const char* format = step < 60 ? "%H:%M:%S" : step < 86400 ? "%H:%M" : "%Y-%m-%d";
  std::string previous_date;
  const double local0 = t0 + d.utc_offset_s;
  for (double lt = std::ceil(local0 / step) * step; lt <= t1 + d.utc_offset_s; lt += step) {
    const double t = lt - d.utc_offset_s;
    const double x = X(t);
    s += Line(x, top1, x, top1 + panel_h, "class=\"grid\"");
    s += Line(x, top2, x, bottom, "class=\"grid\"");
    s += Line(x, bottom, x, bottom + 5, "class=\"axis\"");
    s += Text(x, bottom + 18, FormatLocal(t, d.utc_offset_s, format),
              " class=\"tick\" text-anchor=\"middle\"");
    if (step < 86400) {
      const std::string date = FormatLocal(t, d.utc_offset_s, "%Y-%m-%d");
      if (date != previous_date) {
        s += Text(x, bottom + 31, date, " class=\"tick sub\" text-anchor=\"middle\"");
        previous_date = date;
      }
    }
  }
  s += Text(left + plot_w / 2, H - 4, "version create time (local)",
            " class=\"axis-title\" text-anchor=\"middle\"");

  // The two panels.
  struct Panel {
    double top, max;
    const char* title;
    int decimals;
  };
  const Panel panels[2] = {{top1, max_t, "|&#916;t| (mm)", 2},
                           {top2, max_r, "&#916;rotation (deg)", 3}};
  for (int p = 0; p < 2; ++p) {
    const Panel& panel = panels[p];
    double ymax = panel.max > 0 ? panel.max * 1.12 : 1;
    const double ystep = NiceStep(ymax, 4);
    ymax = std::ceil(ymax / ystep - 1e-9) * ystep;
    auto Y = [&](double v) { return panel.top + panel_h - v / ymax * panel_h; };
    for (double v : Ticks(0, ymax, ystep)) {
      s += Line(left, Y(v), left + plot_w, Y(v), "class=\"grid\"");
      s += Text(left - 7, Y(v) + 4, TickLabel(v, ystep), " class=\"tick\" text-anchor=\"end\"");
    }
    std::snprintf(buf, sizeof(buf),
                  "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" class=\"frame\"/>",
                  left, panel.top, plot_w, panel_h);
    s += buf;
    std::snprintf(
        buf, sizeof(buf),
        " class=\"axis-title\" text-anchor=\"middle\" transform=\"rotate(-90 %.1f %.1f)\"", 16.0,
        panel.top + panel_h / 2);
    s += Text(16, panel.top + panel_h / 2, panel.title, buf);
    // Versions: stems from 0 to the value, then the marker on top.
    std::vector<const ReportVersion*> order;
    for (const auto& v : d.versions) order.push_back(&v);
    // Draw the ACTIVE one last, so that it is never hidden.
    std::stable_sort(order.begin(), order.end(),
                     [](const ReportVersion* a, const ReportVersion* b) {
                       return (a->state == "ACTIVE") < (b->state == "ACTIVE");
                     });
    for (const ReportVersion* v : order) {
      const double value = p == 0 ? v->delta_translation_mm : v->delta_rotation_deg;
      const double x = X(v->create_time_s), y = Y(value);
      s += "<g class=\"version\" data-version=\"" + std::to_string(v->version) + "\"><title>v" +
           std::to_string(v->version) + " " + HtmlEscape(v->state) + "  " +
           HtmlEscape(v->create_time_text) + "\n|&#916;t| " + N(v->delta_translation_mm, 3) +
           " mm, &#916;rot " + N(v->delta_rotation_deg, 4) + " deg, rms " + N(v->rms_mm, 3) +
           " mm, " + std::to_string(v->points_used) + " points" +
           (v->label.empty() ? "" : "\nlabel: " + HtmlEscape(v->label)) +
           (v->rejection_reason.empty() ? "" : "\nrejected: " + HtmlEscape(v->rejection_reason)) +
           "</title>";
      s += Line(x, Y(0), x, y,
                std::string("stroke=\"")
                    .append(StateColor(v->state))
                    .append("\" stroke-opacity=\"0.35\" stroke-width=\"1.5\"")
                    .c_str());
      s += Marker(v->state, x, y);
      if (d.versions.size() <= 40) {
        s += Text(x + 7, y - 6, "v" + std::to_string(v->version), " class=\"vlabel\"");
      }
      s += "</g>";
    }
  }

  // Activation events: vertical lines over both panels, labels in lanes.
  std::vector<const ReportEvent*> events;
  for (const auto& e : d.events) events.push_back(&e);
  std::sort(events.begin(), events.end(),
            [](const ReportEvent* a, const ReportEvent* b) { return a->sequence < b->sequence; });
  double lane_end[3] = {-1e9, -1e9, -1e9};
  for (const ReportEvent* e : events) {
    const double x = X(e->time_s);
    const std::string label = "&#9650; v" + std::to_string(e->version);
    s += "<g class=\"event\" data-sequence=\"" + std::to_string(e->sequence) +
         "\"><title>activation #" + std::to_string(e->sequence) + ": v" +
         std::to_string(e->version) + " ACTIVE" +
         (e->previous_version > 0 ? " (was v" + std::to_string(e->previous_version) + ")" : "") +
         "\n" + HtmlEscape(e->time_text) + " by " +
         (e->actor.empty() ? "-" : HtmlEscape(e->actor)) + "\nreason: " + HtmlEscape(e->reason) +
         "</title>";
    s += Line(x, top1, x, bottom, "class=\"event-line\"");
    const double width = 10 + 7.0 * static_cast<double>(std::to_string(e->version).size() + 2) +
                         6.2 * static_cast<double>(std::min<size_t>(e->reason.size(), 18));
    for (int lane = 0; lane < 3; ++lane) {
      if (x - 4 > lane_end[lane]) {
        std::string reason =
            e->reason.size() > 18 ? e->reason.substr(0, 17) + "\xE2\x80\xA6" : e->reason;
        s += Text(x - 4, 14.0 + 15.0 * lane,
                  label + " <tspan class=\"reason\">" + HtmlEscape(reason) + "</tspan>",
                  " class=\"event-label\"");
        lane_end[lane] = x + width;
        break;
      }
    }
    s += "</g>";
  }
  if (d.versions.empty()) {
    s += Text(left + plot_w / 2, top1 + panel_h / 2, "no calibrations yet",
              " class=\"empty\" text-anchor=\"middle\"");
  }
  s += "</svg>";
  return s;
}

// --- residuals ---------------------------------------------------------------

std::string Residuals(const ReportLatest& l) {
  constexpr double W = 1000, left = 74, right = 24, top = 24, plot_h = 230;
  const double plot_w = W - left - right, bottom = top + plot_h, H = bottom + 58;
  double ymax = std::max(l.robust_threshold_mm, l.rms_mm);
  for (const auto& r : l.residuals) ymax = std::max(ymax, r.norm_mm);
  ymax = ymax > 0 ? ymax * 1.12 : 1;
  const double ystep = NiceStep(ymax, 5);
  ymax = std::ceil(ymax / ystep - 1e-9) * ystep;
  auto Y = [&](double v) { return bottom - v / ymax * plot_h; };

  std::string s;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "<svg id=\"residuals\" class=\"chart\" viewBox=\"0 0 %.0f %.0f\" role=\"img\" "
                "aria-label=\"residuals per point\">",
                W, H);
  s += buf;
  for (double v : Ticks(0, ymax, ystep)) {
    s += Line(left, Y(v), left + plot_w, Y(v), "class=\"grid\"");
    s += Text(left - 7, Y(v) + 4, TickLabel(v, ystep), " class=\"tick\" text-anchor=\"end\"");
  }
  std::snprintf(buf, sizeof(buf),
                " class=\"axis-title\" text-anchor=\"middle\" transform=\"rotate(-90 16 %.1f)\"",
                top + plot_h / 2);
  s += Text(16, top + plot_h / 2, "residual |r| (mm)", buf);
  const size_t n = l.residuals.size();
  const double band = n > 0 ? plot_w / static_cast<double>(n) : plot_w;
  const size_t label_every = std::max<size_t>(1, static_cast<size_t>(std::ceil(24.0 / band)));
  for (size_t i = 0; i < n; ++i) {
    const ReportResidual& r = l.residuals[i];
    const double x = left + band * (static_cast<double>(i) + 0.5) - std::min(band * 0.7, 44.0) / 2;
    const double w = std::min(band * 0.7, 44.0);
    std::snprintf(buf, sizeof(buf),
                  "<rect class=\"bar%s\" x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" "
                  "fill=\"%s\">",
                  r.outlier ? " outlier" : "", x, Y(r.norm_mm), w, Y(0) - Y(r.norm_mm),
                  r.outlier ? kOutlier : kInlier);
    s += buf;
    s += "<title>point " + HtmlEscape(r.point_id) + ": " + N(r.norm_mm, 3) + " mm" +
         (r.outlier ? " (outlier)" : "") + "</title></rect>";
    if (i % label_every == 0) {
      s += Text(x + w / 2, bottom + 15, HtmlEscape(r.point_id),
                " class=\"tick\" text-anchor=\"middle\"");
    }
  }
  s += Text(left + plot_w / 2, bottom + 34, "point (in solve order)",
            " class=\"axis-title\" text-anchor=\"middle\"");
  if (l.rms_mm > 0) {
    s += Line(left, Y(l.rms_mm), left + plot_w, Y(l.rms_mm), "class=\"rms-line\"");
    s += Text(left + plot_w - 4, Y(l.rms_mm) - 4, "rms " + N(l.rms_mm, 3) + " mm",
              " class=\"line-label\" text-anchor=\"end\"");
  }
  if (l.robust_threshold_mm > 0) {
    s += Line(left, Y(l.robust_threshold_mm), left + plot_w, Y(l.robust_threshold_mm),
              "class=\"threshold-line\"");
    s += Text(left + 6, Y(l.robust_threshold_mm) - 4,
              "robust threshold " + N(l.robust_threshold_mm, 3) + " mm",
              " class=\"line-label threshold\"");
  }
  std::snprintf(buf, sizeof(buf),
                "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" class=\"frame\"/>",
                left, top, plot_w, plot_h);
  s += buf;
  if (n == 0) {
    s += Text(left + plot_w / 2, top + plot_h / 2, "no residuals",
              " class=\"empty\" text-anchor=\"middle\"");
  }
  s += "</svg>";
  return s;
}

// --- point layout ------------------------------------------------------------

std::string Layout(const ReportLatest& l) {
  constexpr double W = 1000, view_w = 500, left = 62, right = 20, top = 34, max_plot_h = 400;
  const double plot_w = view_w - left - right;
  // The extent of everything drawn, in robot 1's frame (mm).
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::min(0.0, l.translation_mm[k]);
    hi[k] = std::max(0.0, l.translation_mm[k]);
  }
  for (const auto& p : l.points) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p.b1_mm[k]);
      hi[k] = std::max(hi[k], p.b1_mm[k]);
    }
  }
  double biggest = 0;
  for (int k = 0; k < 3; ++k) biggest = std::max(biggest, hi[k] - lo[k]);
  if (biggest <= 0) biggest = 1000;
  const double axis_len = 0.12 * biggest;
  for (int k = 0; k < 3; ++k) {  // room for the base axes and a margin
    const double margin = 0.06 * biggest + axis_len * 0.2;
    lo[k] -= margin;
    hi[k] += margin;
    if (hi[k] - lo[k] < 0.2 * biggest) {
      const double mid = 0.5 * (hi[k] + lo[k]);
      lo[k] = mid - 0.1 * biggest;
      hi[k] = mid + 0.1 * biggest;
    }
  }
  // Robot-2 axes must fit too.
  for (int j = 0; j < 3; ++j) {
    for (int k = 0; k < 3; ++k) {
      const double tip = l.translation_mm[k] + axis_len * l.rotation[3 * k + j];
      lo[k] = std::min(lo[k], tip - 0.03 * biggest);
      hi[k] = std::max(hi[k], tip + 0.03 * biggest);
    }
    lo[j] = std::min(lo[j], -0.03 * biggest);
    hi[j] = std::max(hi[j], axis_len + 0.03 * biggest);
  }
  const double scale = std::min({plot_w / (hi[0] - lo[0]), max_plot_h / (hi[1] - lo[1]),
                                 max_plot_h / (hi[2] - lo[2])});  // px per mm, both views
  const double h_y = (hi[1] - lo[1]) * scale, h_z = (hi[2] - lo[2]) * scale;
  const double used_w = (hi[0] - lo[0]) * scale;
  const double H = top + std::max(h_y, h_z) + 52;
  const double step = NiceStep(biggest, 6);

  std::string s;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "<svg id=\"layout\" class=\"chart\" viewBox=\"0 0 %.0f %.0f\" role=\"img\" "
                "aria-label=\"point layout, top and side views\">",
                W, H);
  s += buf;
  for (int view = 0; view < 2; ++view) {
    const int vk = view == 0 ? 1 : 2;  // vertical axis: y (top view) or z (side view)
    const double x0 = view * view_w + left;
    const double ph = vk == 1 ? h_y : h_z;
    auto PX = [&](double v) { return x0 + (v - lo[0]) * scale; };
    auto PY = [&](double v) { return top + ph - (v - lo[vk]) * scale; };
    s += Text(
        x0, top - 14,
        view == 0 ? "Top view (x&#8211;y), robot 1 frame" : "Side view (x&#8211;z), robot 1 frame",
        " class=\"view-title\"");
    for (double v : Ticks(lo[0], hi[0], step)) {
      s += Line(PX(v), top, PX(v), top + ph, "class=\"grid\"");
      s += Text(PX(v), top + ph + 15, TickLabel(v, step), " class=\"tick\" text-anchor=\"middle\"");
    }
    for (double v : Ticks(lo[vk], hi[vk], step)) {
      s += Line(x0, PY(v), x0 + used_w, PY(v), "class=\"grid\"");
      s += Text(x0 - 6, PY(v) + 4, TickLabel(v, step), " class=\"tick\" text-anchor=\"end\"");
    }
    std::snprintf(buf, sizeof(buf),
                  "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" class=\"frame\"/>",
                  x0, top, used_w, ph);
    s += buf;
    s += Text(x0 + used_w / 2, top + ph + 32, "x (mm)",
              " class=\"axis-title\" text-anchor=\"middle\"");
    std::snprintf(
        buf, sizeof(buf),
        " class=\"axis-title\" text-anchor=\"middle\" transform=\"rotate(-90 %.1f %.1f)\"", x0 - 46,
        top + ph / 2);
    s += Text(x0 - 46, top + ph / 2, vk == 1 ? "y (mm)" : "z (mm)", buf);

    // Base frames: robot 1 at the origin, robot 2 at t (axes = columns of R).
    for (int robot = 0; robot < 2; ++robot) {
      const double ox = robot == 0 ? 0 : l.translation_mm[0];
      const double ov = robot == 0 ? 0 : l.translation_mm[vk];
      for (int j = 0; j < 3; ++j) {
        const double ax = robot == 0 ? (j == 0 ? 1 : 0) : l.rotation[0 + j];
        const double av = robot == 0 ? (j == vk ? 1 : 0) : l.rotation[3 * vk + j];
        if (std::hypot(ax, av) < 0.15) continue;  // pointing into the page
        const double ex = ox + axis_len * ax, ev = ov + axis_len * av;
        std::snprintf(buf, sizeof(buf), "stroke=\"%s\" stroke-width=\"2\" stroke-linecap=\"round\"",
                      kAxisColor[j]);
        s += Line(PX(ox), PY(ov), PX(ex), PY(ev), buf);
        std::snprintf(buf, sizeof(buf), " class=\"axis-letter\" fill=\"%s\" text-anchor=\"middle\"",
                      kAxisColor[j]);
        s += Text(PX(ox + axis_len * 1.18 * ax), PY(ov + axis_len * 1.18 * av) + 4,
                  std::string(1, "xyz"[j]), buf);
      }
      const double cx = PX(ox), cy = PY(ov);
      if (robot == 0) {
        std::snprintf(
            buf, sizeof(buf),
            "<g class=\"base\"><title>robot 1 base origin (0, 0, 0)</title><rect x=\"%.1f\" "
            "y=\"%.1f\" width=\"10\" height=\"10\" fill=\"#222\"/></g>",
            cx - 5, cy - 5);
        s += buf;
        s += Text(cx + 8, cy + 16, "R1 base", " class=\"base-label\"");
      } else {
        std::snprintf(
            buf, sizeof(buf),
            "<g class=\"base\"><title>robot 2 base origin t = (%s, %s, %s) mm</title><path "
            "d=\"M%.1f %.1fl7 7l-7 7l-7 -7z\" fill=\"#7b3294\"/></g>",
            N(l.translation_mm[0]).c_str(), N(l.translation_mm[1]).c_str(),
            N(l.translation_mm[2]).c_str(), cx, cy - 7);
        s += buf;
        s += Text(cx + 9, cy + 16, "R2 base", " class=\"base-label\"");
      }
    }
    // Points: excluded first (underneath), outliers last (on top).
    for (int pass = 0; pass < 3; ++pass) {
      for (const auto& p : l.points) {
        const int kind = p.excluded ? 0 : p.outlier ? 2 : 1;
        if (kind != pass) continue;
        const double cx = PX(p.b1_mm[0]), cy = PY(p.b1_mm[vk]);
        const char* shape =
            kind == 0   ? "r=\"4\" fill=\"#fff\" stroke=\"#999\" stroke-width=\"1.5\""
            : kind == 2 ? "r=\"5.5\" fill=\"#D55E00\" stroke=\"#7a2e00\" stroke-width=\"1.5\""
                        : "r=\"4.5\" fill=\"#0072B2\"";
        std::snprintf(buf, sizeof(buf), "<g class=\"point%s\"><circle cx=\"%.1f\" cy=\"%.1f\" %s/>",
                      kind == 2   ? " outlier"
                      : kind == 0 ? " excluded"
                                  : "",
                      cx, cy, shape);
        s += buf;
        s += "<title>point " + HtmlEscape(p.id) + ": (" + N(p.b1_mm[0]) + ", " + N(p.b1_mm[1]) +
             ", " + N(p.b1_mm[2]) + ") mm" + (kind == 2 ? ", outlier" : "") +
             (kind == 0 ? ", excluded" : "") + "</title>";
        s += Text(cx + 6, cy - 6, HtmlEscape(p.id),
                  kind == 0 ? " class=\"plabel excluded\"" : " class=\"plabel\"");
        s += "</g>";
      }
    }
  }
  s += "</svg>";
  return s;
}

// A small inline legend swatch.
std::string Swatch(const std::string& state) {
  return "<svg class=\"swatch\" viewBox=\"0 0 16 16\" width=\"16\" height=\"16\" "
         "aria-hidden=\"true\">" +
         Marker(state, 8, 8) + "</svg>";
}

const char* kCss = R"css(
*{box-sizing:border-box}
body{margin:0;background:#f4f5f7;color:#1d2330;font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,sans-serif}
main{max-width:1080px;margin:0 auto;padding:24px 20px 40px}
header h1{font-size:24px;margin:0 0 2px}
header .sub{color:#5b6475;margin:0 0 16px}
.cards{display:grid;grid-template-columns:repeat(auto-fit,minmax(230px,1fr));gap:12px;margin-bottom:18px;align-items:start}
.card{background:#fff;border:1px solid #dde1e8;border-radius:8px;padding:10px 14px}
.card h3{margin:0 0 6px;font-size:12px;text-transform:uppercase;letter-spacing:.05em;color:#5b6475}
.card.active{border-left:5px solid #009E73}
.card dl{margin:0;display:grid;grid-template-columns:auto 1fr;gap:2px 10px}
.card dt{color:#5b6475}.card dd{margin:0;font-variant-numeric:tabular-nums}
section{background:#fff;border:1px solid #dde1e8;border-radius:8px;padding:14px 16px;margin-bottom:18px}
section h2{font-size:17px;margin:0 0 4px}
section p.note{margin:0 0 8px;color:#5b6475}
svg.chart{width:100%;height:auto;display:block}
svg text{font-family:inherit}
.grid{stroke:#e6e9ef;stroke-width:1}
.axis{stroke:#667;stroke-width:1}
.frame{fill:none;stroke:#b8bfcc;stroke-width:1}
.tick{font-size:11px;fill:#4a5263}
.tick.sub{fill:#8a92a3;font-size:10px}
.axis-title{font-size:12px;fill:#333b4d}
.view-title{font-size:13px;font-weight:600;fill:#1d2330}
.vlabel{font-size:10px;fill:#4a5263}
.event-line{stroke:#006b4f;stroke-width:1.5;stroke-dasharray:5 3;opacity:.8}
.event-label{font-size:11px;font-weight:600;fill:#006b4f}
.event-label .reason{font-weight:400;fill:#4a5263}
.rms-line{stroke:#333;stroke-width:1;stroke-dasharray:2 3}
.threshold-line{stroke:#D55E00;stroke-width:1.5;stroke-dasharray:7 4}
.line-label{font-size:11px;fill:#333}
.line-label,.event-label,.plabel,.base-label,.vlabel{paint-order:stroke;stroke:#fff;stroke-width:3px;stroke-linejoin:round}
.line-label.threshold{fill:#a04000}
.plabel{font-size:10px;fill:#1d2330}
.plabel.excluded{fill:#999}
.base-label{font-size:11px;font-weight:600;fill:#333}
.axis-letter{font-size:11px;font-weight:700}
.empty{font-size:14px;fill:#8a92a3}
.legend{display:flex;flex-wrap:wrap;gap:6px 18px;margin:6px 0 2px;color:#333b4d;font-size:13px}
.legend span{display:inline-flex;align-items:center;gap:5px}
.key{display:inline-block;width:14px;height:10px;border-radius:2px}
.key.line{height:0;border-top:2px dashed #006b4f;border-radius:0}
table{border-collapse:collapse;width:100%;font-size:13px;font-variant-numeric:tabular-nums}
th,td{padding:4px 8px;border-bottom:1px solid #eceef2;text-align:left}
th{color:#5b6475;font-weight:600;background:#fafbfc}
td.num,th.num{text-align:right;white-space:nowrap}
table.versions td,table.events td{white-space:nowrap}
table.versions td:nth-child(9),table.events td:last-child{white-space:normal}
.state{display:inline-block;padding:0 6px;border-radius:9px;font-size:11px;font-weight:600;color:#fff}
.warn{color:#8a4b00}
footer{color:#8a92a3;font-size:12px;text-align:center}
@media print{body{background:#fff}section,.card{break-inside:avoid}}
)css";

std::string StateBadge(const std::string& state) {
  return std::string("<span class=\"state\" style=\"background:") + StateColor(state) + "\">" +
         HtmlEscape(state) + "</span>";
}

std::string RobotCard(const char* title, const ReportRobot& r) {
  std::string s = std::string("<div class=\"card\"><h3>") + title + "</h3><dl>";
  s += "<dt>name</dt><dd>" + (r.display_name.empty() ? "&#8211;" : HtmlEscape(r.display_name)) +
       "</dd>";
  s += "<dt>model</dt><dd>" + (r.model.empty() ? "&#8211;" : HtmlEscape(r.model)) + "</dd>";
  s += "<dt>mount</dt><dd>" + (r.mount.empty() ? "unknown" : HtmlEscape(r.mount)) + "</dd>";
  return s + "</dl></div>";
}

}  // namespace

std::string HtmlEscape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 && c != '\n' && c != '\t') break;
        out += c;
    }
  }
  return out;
}

std::string RenderReportHtml(const ReportData& d) {
  std::string h;
  h += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  h += "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n";
  h += "<title>handclasp report: " + HtmlEscape(d.cell) + "</title>\n<style>" + kCss +
       "</style>\n</head>\n<body>\n<main>\n";

  // Header.
  h += "<header><h1>Cell " + HtmlEscape(d.cell) +
       (d.cell_display_name.empty() ? "" : " &#8211; " + HtmlEscape(d.cell_display_name)) + "</h1>";
  h += "<p class=\"sub\">handclasp calibration report &#183; generated " +
       HtmlEscape(d.generated_time_text) + " &#183; " + std::to_string(d.versions.size()) +
       " version" + (d.versions.size() == 1 ? "" : "s") + ", " + std::to_string(d.events.size()) +
       " activation event" + (d.events.size() == 1 ? "" : "s") + "</p>";
  h += "<div class=\"cards\">" + RobotCard("Robot 1 (frame b1)", d.robot1) +
       RobotCard("Robot 2 (frame b2)", d.robot2);
  h += std::string("<div class=\"card") + (d.reference_is_active ? " active" : "") + "\"><h3>";
  if (d.reference_version == 0) {
    h += "Active calibration</h3><p>no calibrations yet</p>";
  } else {
    h += std::string(d.reference_is_active ? "Active calibration"
                                           : "No active calibration; latest") +
         "</h3><dl><dt>version</dt><dd>v" + std::to_string(d.reference_version) + "</dd>";
    for (const auto& [key, value] : d.reference_summary) {
      h += "<dt>" + HtmlEscape(key) + "</dt><dd>" + HtmlEscape(value) + "</dd>";
    }
    h += "</dl>";
  }
  h += "</div></div></header>\n";

  // 1. Timeline.
  h += "<section><h2>History</h2><p class=\"note\">Change of every version relative to " +
       (d.reference_version == 0
            ? std::string("the active version")
            : std::string(d.reference_is_active ? "the active version v" : "the latest version v") +
                  std::to_string(d.reference_version)) +
       ": distance between the robot-2 base origins and the geodesic angle between the "
       "rotations. Hover a marker or an event line for details.</p>";
  h += Timeline(d);
  h += "<div class=\"legend\">";
  for (const char* state : {"ACTIVE", "SUPERSEDED", "CANDIDATE", "REJECTED"}) {
    h += std::string("<span>") + Swatch(state) + state + "</span>";
  }
  h +=
      "<span><i class=\"key line\"></i>activation event (&#9650; version made active)</span></div>";
  if (!d.events_note.empty()) h += "<p class=\"note warn\">" + HtmlEscape(d.events_note) + "</p>";
  if (!d.events.empty()) {
    h += "<table class=\"events\"><tr><th class=\"num\">#</th><th>time</th><th>activated</th>"
         "<th>was</th><th>by</th><th>reason</th></tr>";
    std::vector<const ReportEvent*> events;
    for (const auto& e : d.events) events.push_back(&e);
    std::sort(events.begin(), events.end(),
              [](const ReportEvent* a, const ReportEvent* b) { return a->sequence > b->sequence; });
    for (const ReportEvent* e : events) {
      h += "<tr><td class=\"num\">" + std::to_string(e->sequence) + "</td><td>" +
           HtmlEscape(e->time_text) + "</td><td>v" + std::to_string(e->version) + "</td><td>" +
           (e->previous_version > 0 ? "v" + std::to_string(e->previous_version) : "&#8211;") +
           "</td><td>" + HtmlEscape(e->actor) + "</td><td>" + HtmlEscape(e->reason) + "</td></tr>";
    }
    h += "</table>";
  }
  h += "</section>\n";

  // Versions table.
  if (!d.versions.empty()) {
    std::vector<const ReportVersion*> versions;
    for (const auto& v : d.versions) versions.push_back(&v);
    std::sort(versions.begin(), versions.end(), [](const ReportVersion* a, const ReportVersion* b) {
      return a->version > b->version;
    });
    h += "<section><h2>Versions</h2><table class=\"versions\"><tr><th>version</th><th>state</th>"
         "<th>created</th><th class=\"num\">|&#916;t| (mm)</th><th class=\"num\">&#916;rot "
         "(deg)</th><th class=\"num\">rms (mm)</th><th class=\"num\">points</th><th>estimator</th>"
         "<th>label</th><th>author</th></tr>";
    for (const ReportVersion* v : versions) {
      h += "<tr><td>v" + std::to_string(v->version) + "</td><td>" + StateBadge(v->state) +
           "</td><td>" + HtmlEscape(v->create_time_text) + "</td><td class=\"num\">" +
           N(v->delta_translation_mm, 3) + "</td><td class=\"num\">" + N(v->delta_rotation_deg, 4) +
           "</td><td class=\"num\">" + N(v->rms_mm, 3) + "</td><td class=\"num\">" +
           std::to_string(v->points_used) + "</td><td>" + HtmlEscape(v->estimator) + "</td><td>" +
           HtmlEscape(v->label) +
           (v->rejection_reason.empty() ? ""
                                        : std::string(v->label.empty() ? "" : "; ") +
                                              "rejected: " + HtmlEscape(v->rejection_reason)) +
           "</td><td>" + HtmlEscape(v->author) + "</td></tr>";
    }
    h += "</table></section>\n";
  }

  // 2. Residuals and 3. layout of the latest version.
  if (d.has_latest) {
    const ReportLatest& l = d.latest;
    int outliers = 0;
    for (const auto& r : l.residuals) outliers += r.outlier ? 1 : 0;
    h += "<section><h2>Residuals of the latest version, v" + std::to_string(l.version) + " " +
         StateBadge(l.state) + "</h2><p class=\"note\">|b1_p &#8722; (R b2_p + t)| per point; " +
         std::to_string(l.residuals.size()) + " points, rms " + N(l.rms_mm, 3) + " mm, max " +
         N(l.max_residual_mm, 3) + " mm, " + std::to_string(outliers) + " outlier" +
         (outliers == 1 ? "" : "s") + ".</p>";
    h += Residuals(l);
    h += std::string("<div class=\"legend\"><span><i class=\"key\" style=\"background:") + kInlier +
         "\"></i>inlier</span><span><i class=\"key\" style=\"background:" + kOutlier +
         "\"></i>outlier</span><span><i class=\"key\" style=\"border-top:2px dotted "
         "#333;height:0\"></i>rms</span>";
    if (l.robust_threshold_mm > 0) {
      h += std::string("<span><i class=\"key\" style=\"border-top:2px dashed ") + kOutlier +
           ";height:0\"></i>robust threshold</span>";
    }
    h += "</div>";
    h += "<h2 style=\"margin-top:14px\">95% bounds</h2>";
    if (l.has_uncertainty) {
      const char* axes[3] = {"x", "y", "z"};
      h += "<table class=\"bounds\"><tr><th>quantity</th><th class=\"num\">value</th><th "
           "class=\"num\">&#177; 95%</th></tr>";
      for (int k = 0; k < 3; ++k) {
        h += std::string("<tr><td>translation ") + axes[k] + " (mm)</td><td class=\"num\">" +
             N(l.translation_mm[k], 3) + "</td><td class=\"num\">" +
             N(l.translation_ci95_mm[k], 3) + "</td></tr>";
      }
      h += "<tr><td>rotation, geodesic (deg)</td><td class=\"num\">&#8211;</td><td class=\"num\">" +
           N(l.rotation_ci95_deg, 4) + "</td></tr>";
      h += "<tr><td>residual sigma per coordinate (mm)</td><td class=\"num\">" + N(l.sigma_mm, 3) +
           "</td><td class=\"num\">" + HtmlEscape(l.uncertainty_source) + "</td></tr>";
      h += "<tr><td>degrees of freedom</td><td class=\"num\">" +
           (std::isfinite(l.degrees_of_freedom) ? N(l.degrees_of_freedom, 0)
                                                : std::string("&#8734;")) +
           "</td><td></td></tr></table>";
    } else {
      h += "<p class=\"note\">not available for this version (no redundancy and no a-priori "
           "sigma)</p>";
    }
    for (const auto& w : l.warnings)
      h += "<p class=\"note warn\">&#9888; " + HtmlEscape(w) + "</p>";
    h += "</section>\n";

    h += "<section><h2>Point layout of v" + std::to_string(l.version) +
         "</h2><p class=\"note\">The handclasp points in robot 1's base frame, both views at the "
         "same scale (equal aspect). Robot 2's base is drawn at t with its axes (columns of "
         "R).</p>";
    h += Layout(l);
    h += std::string("<div class=\"legend\"><span><i class=\"key\" style=\"background:") + kInlier +
         ";border-radius:7px;width:10px\"></i>point</span><span><i class=\"key\" "
         "style=\"background:" +
         kOutlier +
         ";border-radius:7px;width:10px\"></i>outlier</span><span><i class=\"key\" "
         "style=\"border:1.5px solid #999;border-radius:7px;width:10px\"></i>excluded</span>";
    for (int j = 0; j < 3; ++j) {
      h += std::string("<span><i class=\"key\" style=\"background:") + kAxisColor[j] +
           ";height:3px\"></i>" + "xyz"[j] + " axis</span>";
    }
    h += "</div></section>\n";
  }
  h += "<footer>handclasp &#183; cell " + HtmlEscape(d.cell) + " &#183; " +
       HtmlEscape(d.generated_time_text) + "</footer>\n</main>\n</body>\n</html>\n";
  return h;
}

}  // namespace handclasp::cli
