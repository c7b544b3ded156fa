// .npz writer: .npy members in a zip written with zlib (format notes in npz.h).
#include "kinematics/formats/npz.h"

#include <zlib.h>

#include <algorithm>
#include <climits>
#include <cstring>
#include <stdexcept>

#include "core/binary_io.h"

namespace mf::kin {

namespace {

constexpr uint32_t kLocalHeaderSig = 0x04034b50;
constexpr uint32_t kCentralHeaderSig = 0x02014b50;
constexpr uint32_t kEndRecordSig = 0x06054b50;
constexpr uint16_t kVersionNeeded = 20;                 // 2.0: DEFLATE
constexpr uint16_t kVersionMadeBy = (3 << 8) | 20;      // Unix, 2.0
constexpr uint16_t kFlagUtf8 = 0x0800;                  // general purpose bit 11: UTF-8 names
constexpr uint16_t kDosTime = 0;                        // 00:00:00
constexpr uint16_t kDosDate = (0 << 9) | (1 << 5) | 1;  // 1980-01-01
constexpr uint32_t kExternalAttr = 0100644u << 16;      // -rw-r--r--
constexpr uint64_t kZipLimit = 0xFFFFFFFFull;           // without Zip64

// CRC-32 over a buffer of any size (zlib's crc32 takes uInt lengths).
uint32_t crc32_update(uint32_t crc, const void* p, uint64_t n) {
  const Bytef* b = static_cast<const Bytef*>(p);
  while (n > 0) {
    const uInt take = static_cast<uInt>(std::min<uint64_t>(n, 1u << 30));
    crc = static_cast<uint32_t>(::crc32(crc, b, take));
    b += take;
    n -= take;
  }
  return crc;
}

// Raw DEFLATE (no zlib/gzip wrapper, windowBits -15) of header then data.
std::string deflate_raw(const std::string& header, const void* data, uint64_t data_bytes, const std::string& what) {
  z_stream zs;
  std::memset(&zs, 0, sizeof zs);
  if (deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    throw std::runtime_error("NpzWriter: zlib deflateInit2 failed for " + what);
  std::string out;
  std::vector<unsigned char> chunk(1 << 18);
  const unsigned char* pieces[2] = {reinterpret_cast<const unsigned char*>(header.data()),
                                    static_cast<const unsigned char*>(data)};
  const uint64_t sizes[2] = {header.size(), data_bytes};
  int rc = Z_OK;
  for (int piece = 0; piece < 2; ++piece) {
    const unsigned char* p = pieces[piece];
    uint64_t left = sizes[piece];
    do {
      const uInt take = static_cast<uInt>(std::min<uint64_t>(left, 1u << 30));
      zs.next_in = const_cast<Bytef*>(p);
      zs.avail_in = take;
      p += take;
      left -= take;
      const int flush = (piece == 1 && left == 0) ? Z_FINISH : Z_NO_FLUSH;
      do {
        zs.next_out = chunk.data();
        zs.avail_out = static_cast<uInt>(chunk.size());
        rc = deflate(&zs, flush);
        if (rc == Z_STREAM_ERROR) {
          deflateEnd(&zs);
          throw std::runtime_error("NpzWriter: zlib deflate failed for " + what);
        }
        out.append(reinterpret_cast<const char*>(chunk.data()), chunk.size() - zs.avail_out);
      } while (zs.avail_out == 0);
    } while (left > 0);
  }
  deflateEnd(&zs);
  if (rc != Z_STREAM_END) throw std::runtime_error("NpzWriter: zlib deflate did not finish for " + what);
  return out;
}

std::string shape_tuple(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(shape[i]);
  }
  if (shape.size() == 1) s += ",";
  return s + ")";
}

}  // namespace

std::string npy_header(const std::string& descr, const std::vector<int64_t>& shape) {
  std::string dict = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape_tuple(shape) + ", }";
  // magic (6) + version (2) + u16 length (2) + dict + padding + '\n' = a multiple of 64.
  const size_t unpadded = 10 + dict.size() + 1;
  dict.append((64 - unpadded % 64) % 64, ' ');
  dict += '\n';
  if (dict.size() > 65535) throw std::invalid_argument("npy_header: header of " + std::to_string(dict.size()) + " bytes");
  std::string h = "\x93NUMPY";
  h += '\x01';
  h += '\x00';
  h += static_cast<char>(dict.size() & 0xff);
  h += static_cast<char>(dict.size() >> 8);
  return h + dict;
}

std::u32string utf8_to_utf32(const std::string& s, const std::string& context) {
  std::u32string out;
  size_t i = 0;
  auto bad = [&](size_t at) -> void {
    throw std::invalid_argument(context + ": invalid UTF-8 at byte " + std::to_string(at));
  };
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    int extra = 0;
    char32_t cp = 0;
    if (c < 0x80) extra = 0, cp = c;
    else if ((c & 0xE0) == 0xC0) extra = 1, cp = c & 0x1F;
    else if ((c & 0xF0) == 0xE0) extra = 2, cp = c & 0x0F;
    else if ((c & 0xF8) == 0xF0) extra = 3, cp = c & 0x07;
    else bad(i);
    if (extra > 0 && i + static_cast<size_t>(extra) >= s.size()) bad(i);  // needs bytes i+1 .. i+extra
    for (int k = 1; k <= extra; ++k) {
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) bad(i + k);
      cp = (cp << 6) | (d & 0x3F);
    }
    static constexpr char32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[extra] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) bad(i);
    out += cp;
    i += 1 + extra;
  }
  return out;
}

NpzWriter::NpzWriter(const std::string& path, bool compress)
    : path_(path), compress_(compress), out_(std::make_unique<io::AtomicFileWriter>(path, "npz '" + path + "'")) {}

NpzWriter::~NpzWriter() = default;

void NpzWriter::write_shared_header_fields(const Entry& e) {
  io::AtomicFileWriter& o = *out_;
  o.u16(kVersionNeeded);
  o.u16(kFlagUtf8);
  o.u16(e.method);
  o.u16(kDosTime);
  o.u16(kDosDate);
  o.u32(e.crc);
  o.u32(static_cast<uint32_t>(e.compressed));
  o.u32(static_cast<uint32_t>(e.uncompressed));
  o.u16(static_cast<uint16_t>(e.filename.size()));
}

void NpzWriter::add_member(const std::string& name, const std::string& header, const void* data, uint64_t data_bytes) {
  if (finished_) throw std::invalid_argument("NpzWriter: add('" + name + "') after finish() (" + path_ + ")");
  if (name.empty()) throw std::invalid_argument("NpzWriter: empty array name (" + path_ + ")");
  if (name.find('\0') != std::string::npos) throw std::invalid_argument("NpzWriter: array name with a NUL (" + path_ + ")");
  utf8_to_utf32(name, "NpzWriter: array name");
  if (!names_.insert(name).second)
    throw std::invalid_argument("NpzWriter: array '" + name + "' added twice (" + path_ + ")");
  if (entries_.size() >= 65535)
    throw std::invalid_argument("NpzWriter: more than 65535 arrays (no Zip64 support) (" + path_ + ")");

  Entry e;
  e.filename = name + ".npy";
  if (e.filename.size() > 65535) throw std::invalid_argument("NpzWriter: array name of " + std::to_string(name.size()) + " bytes");
  e.uncompressed = header.size() + data_bytes;
  e.crc = crc32_update(crc32_update(0, header.data(), header.size()), data, data_bytes);
  std::string deflated;
  e.method = 0;
  if (compress_) {
    deflated = deflate_raw(header, data, data_bytes, "'" + name + "'");
    if (deflated.size() < e.uncompressed) e.method = 8;
  }
  e.compressed = e.method == 8 ? deflated.size() : e.uncompressed;
  e.offset = offset_;
  if (e.uncompressed > kZipLimit || e.compressed > kZipLimit || e.offset > kZipLimit)
    throw std::invalid_argument("NpzWriter: array '" + name + "' (" + std::to_string(e.uncompressed) +
                                " bytes at offset " + std::to_string(e.offset) +
                                ") passes the 4 GiB zip limit (no Zip64 support) (" + path_ + ")");

  io::AtomicFileWriter& o = *out_;
  o.u32(kLocalHeaderSig);
  write_shared_header_fields(e);
  o.u16(0);  // extra field length
  o.bytes(e.filename);
  if (e.method == 8) {
    o.bytes(deflated);
  } else {
    o.bytes(header);
    o.write(data, data_bytes);
  }
  offset_ += 30 + e.filename.size() + e.compressed;
  entries_.push_back(std::move(e));
}

namespace {
// Number of elements of an array of `shape`; a negative dim is refused naming the array.
uint64_t npz_element_count(const std::string& name, const std::vector<int64_t>& shape) {
  uint64_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) throw std::invalid_argument("NpzWriter: array '" + name + "' has a negative dim");
    n *= static_cast<uint64_t>(d);
  }
  return n;
}
}  // namespace

void NpzWriter::add(const std::string& name, const float* data, const std::vector<int64_t>& shape) {
  add_member(name, npy_header("<f4", shape), data, sizeof(float) * npz_element_count(name, shape));
}
void NpzWriter::add(const std::string& name, const double* data, const std::vector<int64_t>& shape) {
  add_member(name, npy_header("<f8", shape), data, sizeof(double) * npz_element_count(name, shape));
}
void NpzWriter::add(const std::string& name, const int32_t* data, const std::vector<int64_t>& shape) {
  add_member(name, npy_header("<i4", shape), data, sizeof(int32_t) * npz_element_count(name, shape));
}
void NpzWriter::add(const std::string& name, const int64_t* data, const std::vector<int64_t>& shape) {
  add_member(name, npy_header("<i8", shape), data, sizeof(int64_t) * npz_element_count(name, shape));
}

namespace {
// Values as '<U{width}' elements: UTF-32LE, zero padded.
std::vector<char32_t> utf32_padded(const std::vector<std::string>& values, const std::string& name, size_t& width) {
  std::vector<std::u32string> cps;
  width = 1;
  for (const std::string& v : values) {
    cps.push_back(utf8_to_utf32(v, "NpzWriter: array '" + name + "'"));
    width = std::max(width, cps.back().size());
  }
  std::vector<char32_t> out(values.size() * width, U'\0');
  for (size_t i = 0; i < cps.size(); ++i) std::copy(cps[i].begin(), cps[i].end(), out.begin() + i * width);
  return out;
}
}  // namespace

void NpzWriter::add_strings(const std::string& name, const std::vector<std::string>& values) {
  size_t width = 1;
  const std::vector<char32_t> data = utf32_padded(values, name, width);
  add_member(name, npy_header("<U" + std::to_string(width), {static_cast<int64_t>(values.size())}), data.data(),
             sizeof(char32_t) * data.size());
}

void NpzWriter::add_string(const std::string& name, const std::string& value) {
  size_t width = 1;
  const std::vector<char32_t> data = utf32_padded({value}, name, width);
  add_member(name, npy_header("<U" + std::to_string(width), {}), data.data(), sizeof(char32_t) * data.size());
}

void NpzWriter::finish() {
  if (finished_) throw std::invalid_argument("NpzWriter: finish() twice (" + path_ + ")");
  io::AtomicFileWriter& o = *out_;
  const uint64_t cd_offset = offset_;
  uint64_t cd_size = 0;
  for (const Entry& e : entries_) {
    o.u32(kCentralHeaderSig);
    o.u16(kVersionMadeBy);
    write_shared_header_fields(e);
    o.u16(0);  // extra
    o.u16(0);  // comment
    o.u16(0);  // disk number start
    o.u16(0);  // internal attributes
    o.u32(kExternalAttr);
    o.u32(static_cast<uint32_t>(e.offset));
    o.bytes(e.filename);
    cd_size += 46 + e.filename.size();
  }
  if (cd_offset > kZipLimit || cd_size > kZipLimit)
    throw std::invalid_argument("NpzWriter: archive passes the 4 GiB zip limit (no Zip64 support) (" + path_ + ")");
  o.u32(kEndRecordSig);
  o.u16(0);  // this disk
  o.u16(0);  // disk with the central directory
  o.u16(static_cast<uint16_t>(entries_.size()));
  o.u16(static_cast<uint16_t>(entries_.size()));
  o.u32(static_cast<uint32_t>(cd_size));
  o.u32(static_cast<uint32_t>(cd_offset));
  o.u16(0);  // comment length
  o.commit();
  finished_ = true;
}

}  // namespace mf::kin
