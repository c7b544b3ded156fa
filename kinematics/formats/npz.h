// NumPy .npz writer: a zip archive of .npy members, as np.savez (stored) or
// np.savez_compressed (DEFLATE) write it, readable with np.load(path)["name"].
//
// .npy (format 1.0): "\x93NUMPY", 0x01 0x00, u16 header length, an ASCII Python dict
// "{'descr': '<f4', 'fortran_order': False, 'shape': (T, D), }" padded with spaces and ended
// by '\n' so that the data starts at a multiple of 64 bytes, then the data in C order.
// Strings are '<U{n}' arrays: n UTF-32LE code points per element, zero padded.
//
// Zip (APPNOTE 6.3): per member a local header (method 8 = raw DEFLATE through zlib's deflate
// with windowBits -15, or 0 = stored when deflating does not shrink it), CRC-32 from zlib, sizes
// known up front (no data descriptor), UTF-8 names (flag bit 11), time 1980-01-01 00:00 (so the
// same arrays give the same bytes); then the central directory and the end record. No Zip64:
// a member or archive past 4 GiB, or more than 65535 members, throws.
//
// The file is written atomically (binary_io.h): nothing appears at `path` until finish().
#pragma once
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace mf::io {
class AtomicFileWriter;
}

namespace mf::kin {

// The .npy bytes before the data: magic, version 1.0, header length, padded dict.
// `descr` is a NumPy type string ("<f4", "<f8", "<i4", "<i8", "|u1", "<U12").
std::string npy_header(const std::string& descr, const std::vector<int64_t>& shape);

class NpzWriter {
 public:
  // Opens the temporary file. Throws mf::io::FramedFileError(Io) naming the path.
  explicit NpzWriter(const std::string& path, bool compress = true);
  ~NpzWriter();  // without finish(): nothing is written at `path`
  NpzWriter(const NpzWriter&) = delete;
  NpzWriter& operator=(const NpzWriter&) = delete;

  // Adds member "<name>.npy" holding `data` (product of `shape` values, C order). Throws
  // std::invalid_argument ("NpzWriter: ...") for an empty or duplicate name, a name with a NUL,
  // negative dims, or after finish().
  void add(const std::string& name, const float* data, const std::vector<int64_t>& shape);
  void add(const std::string& name, const double* data, const std::vector<int64_t>& shape);
  void add(const std::string& name, const int32_t* data, const std::vector<int64_t>& shape);
  void add(const std::string& name, const int64_t* data, const std::vector<int64_t>& shape);
  // 1-D '<U{n}' array (n = the longest value in code points, at least 1). UTF-8 input; invalid
  // UTF-8 throws.
  void add_strings(const std::string& name, const std::vector<std::string>& values);
  // 0-d '<U{n}' array (np.load(...)["meta"].item() gives the string back).
  void add_string(const std::string& name, const std::string& value);

  // Writes the central directory and the end record and commits the file.
  void finish();
  int num_members() const { return static_cast<int>(entries_.size()); }

 private:
  struct Entry {
    std::string filename;  // "<name>.npy"
    uint32_t crc = 0;
    uint64_t compressed = 0, uncompressed = 0, offset = 0;
    uint16_t method = 0;
  };
  void add_member(const std::string& name, const std::string& header, const void* data, uint64_t data_bytes);
  // The fields a member's local header and its central directory record share, in their order:
  // version needed, flags, method, time, date, CRC, sizes, name length.
  void write_shared_header_fields(const Entry& e);

  std::string path_;
  bool compress_;
  std::unique_ptr<io::AtomicFileWriter> out_;
  std::vector<Entry> entries_;
  std::set<std::string> names_;
  uint64_t offset_ = 0;
  bool finished_ = false;
};

// UTF-8 -> code points; throws std::invalid_argument("<context>: invalid UTF-8 at byte i").
std::u32string utf8_to_utf32(const std::string& s, const std::string& context);

}  // namespace mf::kin
