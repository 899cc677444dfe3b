// Small helpers for the aligned plain-text output of the commands.
#pragma once

#include <algorithm>
#include <cstdio>
#include <string>

namespace handclasp::cli {

// `value` with `decimals` decimals; "-0.000" (a rounded tiny negative, which
// reads as a sign error) becomes "0.000".
inline std::string Fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  std::string text = buffer;
  if (text[0] == '-' && text.find_first_not_of("-0.") == std::string::npos) {
    text.erase(0, 1);
  }
  return text;
}

// Shortest "%g" form, e.g. 0.2, 90, 1e-05.
inline std::string Short(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%g", value);
  return buffer;
}

inline std::string PadLeft(const std::string& s, size_t width) {
  return s.size() >= width ? s : std::string(width - s.size(), ' ') + s;
}

inline std::string PadRight(const std::string& s, size_t width) {
  return s.size() >= width ? s : s + std::string(width - s.size(), ' ');
}

// "x 1303.300   y -102.300   z 1386.300" with the numbers right-aligned to a
// common width, so that rows of a summary line up.
inline std::string LabeledValues(const char* const labels[3], const double values[3],
                                 int decimals) {
  std::string numbers[3];
  size_t width = 0;
  for (int i = 0; i < 3; ++i) {
    numbers[i] = Fixed(values[i], decimals);
    width = std::max(width, numbers[i].size());
  }
  std::string out;
  for (int i = 0; i < 3; ++i) {
    if (i > 0) out += "   ";
    out += std::string(labels[i]) + " " + PadLeft(numbers[i], width);
  }
  return out;
}

}  // namespace handclasp::cli
