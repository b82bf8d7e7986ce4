#pragma once
#include "common/progress.h"
// Internal helpers shared by the geometry readers and writers (not part of the
// public interface): error construction, a line/token cursor over text, a
// bounds-checked byte reader, number parsing and formatting.
//
// Everything here is inline: the cursor and number parsing are the hot loop of
// every text reader.
#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "common/error.h"
#include "mesh/io.h"
#include "mesh/types.h"

namespace varimesh::io_detail {

// ---------------------------------------------------------------- errors

// The record an error is about, e.g. {"vertex", 7}. An empty kind means none.
struct Element {
  std::string_view kind;
  std::int64_t index = -1;
};

// Where in the file: a 1-based text line, or a byte offset in binary data.
struct Place {
  std::int64_t line = 0;
  std::int64_t byte_offset = -1;

  static Place at_line(std::int64_t line) { return {line, -1}; }
  static Place at_byte(std::size_t offset) { return {0, std::int64_t(offset)}; }
  bool known() const { return line > 0 || byte_offset >= 0; }
  // "line 12" or "byte offset 4096".
  std::string describe() const {
    if (line > 0) return "line " + std::to_string(line);
    if (byte_offset >= 0) return "byte offset " + std::to_string(byte_offset);
    return "file";
  }
};

// "vertex 7"; just the kind when there is no index.
inline std::string describe(Element element) {
  std::string out(element.kind);
  if (element.index >= 0) {
    out += ' ';
    out += std::to_string(element.index);
  }
  return out;
}

// A token for an error message: clipped, with unprintable bytes replaced.
inline std::string quote(std::string_view token) {
  constexpr std::size_t kMax = 40;
  std::string out = "'";
  for (char c : token.substr(0, kMax)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (token.size() > kMax) out += "...";
  return out + "'";
}

[[noreturn]] inline void fail(std::string code, const std::string& message, Place place = {},
                              Element element = {}) {
  InputError::Location where;
  if (place.line > 0) where.line = place.line;
  if (place.byte_offset >= 0) where.byte_offset = place.byte_offset;
  if (!element.kind.empty()) {
    where.element_kind = std::string(element.kind);
    if (element.index >= 0) where.element = element.index;
  }
  throw InputError(std::move(code), message, std::move(where));
}

// fail() with the message prefixed by the place: "line 12: <detail>".
[[noreturn]] inline void fail_at(std::string code, Place place, Element element,
                                 const std::string& detail) {
  fail(std::move(code), place.describe() + ": " + detail, place, element);
}

// ------------------------------------------------------------ limits

// Vertex and corner indices are stored as Index (int32).
constexpr std::size_t kMaxIndexable = std::size_t(std::numeric_limits<Index>::max());

// Throws too_large when a declared count exceeds `limit` (or what an Index can
// address). Called before anything is allocated from the count.
inline void check_count(std::uint64_t count, std::size_t limit, std::string_view what, Place place) {
  const std::uint64_t effective = std::min<std::uint64_t>(limit, kMaxIndexable);
  if (count > effective)
    fail_at("too_large", place, {},
            "the file declares " + std::to_string(count) + " " + std::string(what) +
                ", more than the limit of " + std::to_string(effective));
}

// Reserves at most what the remaining input could possibly hold, so a forged
// count cannot make us allocate more than the file size justifies.
template <class T>
void reserve_bounded(std::vector<T>& v, std::uint64_t count, std::size_t bytes_left,
                     std::size_t min_record_bytes, std::size_t per_record = 1) {
  const std::uint64_t possible = bytes_left / std::max<std::size_t>(min_record_bytes, 1) + 1;
  v.reserve(v.size() + std::size_t(std::min(count, possible)) * per_record);
}

// " (line 115)" / " (byte offset 96)", or nothing when the place is unknown.
inline std::string place_suffix(Place place) {
  return place.known() ? " (" + place.describe() + ")" : "";
}

// "face 3 refers to vertex 120 but the file has 100 vertices (line 115)".
// `shown` is the index as the file wrote it.
[[noreturn]] inline void fail_index_out_of_range(Element element, std::int64_t shown,
                                                 std::size_t count, Place place,
                                                 std::string_view noun = "vertex",
                                                 std::string_view plural = "vertices") {
  fail("index_out_of_range",
       describe(element) + " refers to " + std::string(noun) + " " + std::to_string(shown) +
           " but the file has " + std::to_string(count) + " " + std::string(plural) +
           place_suffix(place),
       place, element);
}

// Checks a 0-based vertex index used by face `face`; `place` locates the face.
inline Index checked_vertex_index(std::int64_t value, std::size_t vertex_count, std::int64_t face,
                                  Place place) {
  if (value < 0)
    fail("negative_index",
         "face " + std::to_string(face) + " has a negative vertex index " + std::to_string(value) +
             place_suffix(place),
         place, {"face", face});
  if (std::uint64_t(value) >= vertex_count)
    fail_index_out_of_range({"face", face}, value, vertex_count, place);
  return Index(value);
}

inline void check_face_degree(std::uint64_t degree, Element face, Place place) {
  if (degree < 3)
    fail_at("bad_face", place, face,
            describe(face) + " has " + std::to_string(degree) + " vertices; a face needs at least 3");
}

// Face corners are addressed by Index too (PolygonMesh::face_start).
inline void check_corner_total(std::size_t corners, Place place) {
  if (corners > kMaxIndexable)
    fail_at("too_large", place, {}, "the faces have more than " + std::to_string(kMaxIndexable) +
                                        " corners in total");
}

// Labels, tags and references are stored as Index.
inline Index checked_label(std::int64_t value, Place place, Element element, std::string_view what) {
  if (value < std::numeric_limits<Index>::min() || value > std::numeric_limits<Index>::max())
    fail_at("malformed_number", place, element,
            describe(element) + ": " + std::string(what) + " " + std::to_string(value) +
                " does not fit a 32-bit integer");
  return Index(value);
}

inline void require_vertices(std::size_t vertex_count, std::string_view format) {
  if (vertex_count == 0) fail("empty", "the " + std::string(format) + " file has no vertices");
}

// ------------------------------------------------------------ numbers

enum class NumberStatus { ok, malformed, non_finite };

// Whole-token parse. Accepts a leading '+'; rejects nan and inf, and treats a
// value too large for a double as non-finite (a value too small becomes 0).
inline NumberStatus parse_real(std::string_view token, double& value) {
  if (token.starts_with("+-")) return NumberStatus::malformed;
  if (token.starts_with('+')) token.remove_prefix(1);
  const char* first = token.data();
  const char* last = first + token.size();
  auto [end, ec] = std::from_chars(first, last, value, std::chars_format::general);
  if (ec == std::errc::invalid_argument || end != last) return NumberStatus::malformed;
  if (ec == std::errc::result_out_of_range) {
    const auto e = token.find_first_of("eE");
    const bool tiny = e != std::string_view::npos && e + 1 < token.size() && token[e + 1] == '-';
    if (!tiny) return NumberStatus::non_finite;
    value = token[0] == '-' ? -0.0 : 0.0;
    return NumberStatus::ok;
  }
  return std::isfinite(value) ? NumberStatus::ok : NumberStatus::non_finite;
}

// Whole-token decimal integer with an optional sign.
inline bool parse_integer(std::string_view token, std::int64_t& value) {
  if (token.starts_with("+-")) return false;
  if (token.starts_with('+')) token.remove_prefix(1);
  const char* last = token.data() + token.size();
  auto [end, ec] = std::from_chars(token.data(), last, value);
  return ec == std::errc() && end == last;
}

// Shortest text that parses back to exactly the same double.
inline void append_real(std::string& out, double value) {
  char buf[32];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, end);
}

inline void append_integer(std::string& out, std::int64_t value) {
  char buf[24];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, end);
}

// "x y z" separated by single spaces.
inline void append_triple(std::string& out, const std::array<double, 3>& p) {
  append_real(out, p[0]);
  out += ' ';
  append_real(out, p[1]);
  out += ' ';
  append_real(out, p[2]);
}

// ------------------------------------------------------------ text

inline bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

// Walks a text line by line and token by token. Blank lines and comments
// (from `comment` to the end of the line; '\0' disables them) are skipped, and
// the 1-based number of the current line is known for error messages.
class TextCursor {
 public:
  // `start`/`lines_before`: resume after a header read by another cursor.
  explicit TextCursor(std::string_view text, char comment = '#', std::size_t start = 0,
                      std::int64_t lines_before = 0)
      : text_(text), comment_(comment), next_line_(start), pos_(start), line_start_(start),
        line_end_(start), line_(lines_before) {}

  // By default a record's values must be on one line; formats that are a plain
  // token stream (medit) let real()/integer()/count() read on following lines.
  void values_span_lines(bool span) { span_lines_ = span; }

  // Moves to the next line that holds a token. False at the end of the text.
  bool next_line() {
    const char* base = text_.data();
    while (next_line_ < text_.size()) {
      std::size_t start = next_line_;
      const void* nl = std::memchr(base + start, '\n', text_.size() - start);
      const std::size_t eol = nl ? std::size_t(static_cast<const char*>(nl) - base) : text_.size();
      next_line_ = nl ? eol + 1 : text_.size();
      CancellationScope::poll(++line_);
      std::size_t end = eol;
      if (comment_ != '\0') {
        if (const void* c = std::memchr(base + start, comment_, eol - start))
          end = std::size_t(static_cast<const char*>(c) - base);
      }
      while (start < end && is_space(base[start])) ++start;
      if (start < end) {
        pos_ = line_start_ = start;
        line_end_ = end;
        return true;
      }
    }
    pos_ = line_start_ = line_end_ = text_.size();
    return false;
  }

  // Next token of the current line; empty at its end.
  std::string_view token() {
    while (pos_ < line_end_ && is_space(text_[pos_])) ++pos_;
    const std::size_t start = pos_;
    while (pos_ < line_end_ && !is_space(text_[pos_])) ++pos_;
    return text_.substr(start, pos_ - start);
  }

  // Next token, moving on to following lines when needed; empty at the end of the text.
  std::string_view token_any_line() {
    for (;;) {
      if (std::string_view t = token(); !t.empty()) return t;
      if (!next_line()) return {};
    }
  }

  bool line_done() {
    while (pos_ < line_end_ && is_space(text_[pos_])) ++pos_;
    return pos_ >= line_end_;
  }

  // The rest of the current line, trimmed, and consumed.
  std::string_view rest_of_line() {
    line_done();
    std::size_t end = line_end_;
    while (end > pos_ && is_space(text_[end - 1])) --end;
    std::string_view rest = text_.substr(pos_, end - pos_);
    pos_ = line_end_;
    return rest;
  }

  // True when no line after the current one holds a token.
  bool no_more_lines() const {
    TextCursor copy = *this;
    return !copy.next_line();
  }

  std::int64_t line() const { return line_; }
  // The whole current line, comment removed.
  std::string_view current_line() const { return text_.substr(line_start_, line_end_ - line_start_); }
  Place place() const { return Place::at_line(line_); }
  // Offset of the first byte after the current line.
  std::size_t next_line_offset() const { return next_line_; }
  std::size_t bytes_left() const { return text_.size() - std::min(pos_, text_.size()); }

  // A value of a record; `what` names it in messages ("coordinate", "normal").
  double real(Element element, std::string_view what) {
    const std::string_view t = value_token();
    if (t.empty()) fail_missing(element, what);
    double value = 0;
    switch (parse_real(t, value)) {
      case NumberStatus::ok:
        return value;
      case NumberStatus::non_finite:
        fail_at("non_finite", place(), element,
                describe(element) + " has a non-finite " + std::string(what) + " " + quote(t));
      case NumberStatus::malformed:
        break;
    }
    fail_at("malformed_number", place(), element,
            describe(element) + ": " + std::string(what) + " " + quote(t) + " is not a number");
  }

  // Three values, e.g. a position ("coordinate") or a normal ("normal component").
  std::array<double, 3> triple(Element element, std::string_view what) {
    std::array<double, 3> v;
    for (double& c : v) c = real(element, what);
    return v;
  }

  std::int64_t integer(Element element, std::string_view what) {
    const std::string_view t = value_token();
    if (t.empty()) fail_missing(element, what);
    std::int64_t value = 0;
    if (!parse_integer(t, value))
      fail_at("malformed_number", place(), element,
              describe(element) + ": " + std::string(what) + " " + quote(t) +
                  " is not an integer");
    return value;
  }

  // A count (number of vertices of a face, of elements, ...): a non-negative integer.
  std::uint64_t count(Element element, std::string_view what) {
    const std::int64_t value = integer(element, what);
    if (value < 0)
      fail_at("malformed_number", place(), element,
              describe(element) + ": " + std::string(what) + " " + std::to_string(value) +
                  " is negative");
    return std::uint64_t(value);
  }

  // Throws extra_data when the current line still holds a token. `layout` says
  // what the record should hold, e.g. "the 3 columns of the first line".
  void expect_line_end(Element element, std::string_view layout) {
    if (line_done()) return;
    fail_at("extra_data", place(), element,
            describe(element) + " has more values than " + std::string(layout) + ", starting at " +
                quote(token()));
  }

  // A value is missing: the file was cut (last line) or the record is short.
  [[noreturn]] void fail_missing(Element element, std::string_view what) {
    if (no_more_lines())
      fail_at("truncated", place(), element,
              "the file ends inside " + describe(element) + " (expected a " + std::string(what) +
                  ")");
    fail_at("malformed_number", place(), element,
            describe(element) + " is missing a " + std::string(what));
  }

  // The file ended before all declared records were read.
  [[noreturn]] void fail_truncated(std::uint64_t got, std::uint64_t declared,
                                   std::string_view what) {
    fail_at("truncated", place(), {},
            "the file ends after " + std::to_string(got) + " of the " + std::to_string(declared) +
                " declared " + std::string(what));
  }

  // Throws extra_data when anything but blank lines and comments follows.
  void expect_end_of_text(std::string_view after) {
    if (!next_line()) return;
    fail_at("extra_data", place(), {},
            "unexpected data after the " + std::string(after) + ": " + quote(rest_of_line()));
  }

 private:
  std::string_view value_token() { return span_lines_ ? token_any_line() : token(); }

  std::string_view text_;
  char comment_;
  bool span_lines_ = false;
  std::size_t next_line_;  // start of the line after the current one
  std::size_t pos_;         // cursor inside the current line
  std::size_t line_start_;  // first token of the current line
  std::size_t line_end_;    // end of the current line's content (comment removed)
  std::int64_t line_;
};

// ------------------------------------------------------------ binary

// Reads fixed-size little- or big-endian scalars with bounds checks.
class ByteReader {
 public:
  ByteReader(std::string_view data, std::size_t offset, bool big_endian)
      : data_(data), pos_(offset), swap_(big_endian != (std::endian::native == std::endian::big)) {}

  template <class T>
  T read(Element element) {
    require(sizeof(T), element);
    unsigned char raw[sizeof(T)];
    std::memcpy(raw, data_.data() + pos_, sizeof(T));
    if (swap_) std::reverse(raw, raw + sizeof(T));
    T value;
    std::memcpy(&value, raw, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }

  void skip(std::size_t n, Element element) {
    require(n, element);
    pos_ += n;
  }

  // Throws truncated when fewer than n bytes are left.
  void require(std::size_t n, Element element) const {
    if (n <= bytes_left()) return;
    fail_at("truncated", place(), element,
            "the file ends inside " + describe(element) + " (" + std::to_string(n) +
                " bytes needed, " + std::to_string(bytes_left()) + " left)");
  }

  // Throws extra_data when bytes follow the last record.
  void expect_end(std::string_view after) const {
    if (bytes_left() == 0) return;
    fail_at("extra_data", place(), {},
            std::to_string(bytes_left()) + " unexpected bytes after the " + std::string(after));
  }

  std::size_t offset() const { return pos_; }
  std::size_t bytes_left() const { return data_.size() - pos_; }
  Place place() const { return Place::at_byte(pos_); }

 private:
  std::string_view data_;
  std::size_t pos_;
  bool swap_;  // the file's byte order differs from the host's
};

template <class T>
void append_le(std::string& out, T value) {
  unsigned char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(raw, raw + sizeof(T));
  out.append(reinterpret_cast<const char*>(raw), sizeof(T));
}

// ------------------------------------------------------------ attributes

// Per-vertex / per-face attributes count only when complete.
inline bool has_vertex_normals(const PolygonMesh& m) {
  return m.vertex_count() > 0 && m.vertex_normals.size() == m.vertex_count();
}
inline bool has_vertex_labels(const PolygonMesh& m) {
  return m.vertex_count() > 0 && m.vertex_labels.size() == m.vertex_count();
}
inline bool has_face_labels(const PolygonMesh& m) {
  return m.face_count() > 0 && m.face_labels.size() == m.face_count();
}

// ------------------------------------------------------------ per-format entry points

Geometry read_off(std::string_view bytes, const ReadOptions& options);
Geometry read_obj(std::string_view bytes, const ReadOptions& options);
Geometry read_ply(std::string_view bytes, const ReadOptions& options);
Geometry read_stl(std::string_view bytes, const ReadOptions& options);
// `require_normals`: PWN, six columns; otherwise three or six columns.
Geometry read_xyz(std::string_view bytes, bool require_normals, const ReadOptions& options);
Geometry read_medit(std::string_view bytes, const ReadOptions& options);

std::string write_off(const PolygonMesh& mesh);
std::string write_obj(const PolygonMesh& mesh);
std::string write_ply(const PolygonMesh& mesh, bool ascii);
std::string write_stl(const PolygonMesh& mesh, bool ascii);
std::string write_xyz(const PolygonMesh& mesh, bool with_normals);
std::string write_medit(const TetMesh& mesh);
std::string write_vtu(const TetMesh& mesh);
std::string write_msh(const TetMesh& mesh);

// STL: true when the size is exactly 84 + 50 * (the facet count in the header).
bool is_exact_binary_stl(std::string_view bytes);
// OFF header keywords: OFF, COFF, NOFF, CNOFF, STOFF, STCNOFF, ...
bool is_off_keyword(std::string_view token);

}  // namespace varimesh::io_detail
