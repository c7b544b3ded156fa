// Binary file plumbing for the engine's versioned, checksummed file formats: byte sinks (one
// that only counts, one that writes a file atomically), a bounds-checked reader over bytes, the
// "framed file" (magic, version, length, header checksum ... body ... trailer checksum) and its
// tagged sections. Dataset files (kinematics/dataset/dataset.h), checkpoints (nn/checkpoint.h) and the
// .npz writer (kinematics/formats/npz.h) use it.
//
// Framed file, little endian:
//   [0, 8)    magic (8 bytes, e.g. "MFDSET01")
//   [8, 12)   u32 format version
//   [12, 16)  u32 flags (0)
//   [16, 24)  u64 file length in bytes, trailer included
//   [24, 32)  u64 XXH3-64 of bytes [0, 24) (tells a damaged header from a truncated file)
//   body      [32, length - 8): sections, each u32 tag (4 ASCII chars), u64 payload length, payload
//   [len-8, len)  u64 XXH3-64 of bytes [0, len - 8)
//
// Atomic writing: bytes go to "<path>.tmp.<pid>", which is flushed, fsync'ed, renamed over
// <path>, and the directory is fsync'ed; a crash leaves the previous file intact (a killed
// writer can leave its .tmp.<pid> behind; nothing reads it).
//
// Not here: what a body means (each format's own file), compression (npz.cpp uses zlib).
#pragma once
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace mf::io {

// Every failure of this file's functions. The message names the file (the `label` given, e.g.
// "dataset 'out/human.mfds'") and what failed.
class FramedFileError : public std::runtime_error {
 public:
  enum class Kind {
    Io,                  // cannot open / read / write / fsync / rename
    BadMagic,            // not this kind of file
    UnsupportedVersion,  // a version this build does not read
    Truncated,           // ends before the length its header states
    Corrupt,             // checksum mismatch, trailing bytes, a field that overruns its section
  };
  FramedFileError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

// --- writing ---

class ByteSink {
 public:
  virtual ~ByteSink() = default;
  virtual void write(const void* p, size_t n) = 0;
  void u8(uint8_t v) { write(&v, 1); }
  void u16(uint16_t v) { write(&v, 2); }
  void u32(uint32_t v) { write(&v, 4); }
  void u64(uint64_t v) { write(&v, 8); }
  void i64(int64_t v) { write(&v, 8); }
  void f64(double v) { write(&v, 8); }
  void bytes(const std::string& s) { write(s.data(), s.size()); }
  // u32 length, then the bytes (no terminator).
  void str(const std::string& s);
};

// Counts bytes (the sizing pass before a real write).
class CountingSink final : public ByteSink {
 public:
  uint64_t count = 0;
  void write(const void*, size_t n) override { count += n; }
};

// Appends to a string (small payloads built in memory).
class StringSink final : public ByteSink {
 public:
  std::string data;
  void write(const void* p, size_t n) override { data.append(static_cast<const char*>(p), n); }
};

// A file written atomically (see the header comment), buffered, with an XXH3-64 of every byte
// given to write(). Nothing appears at `path` until commit(); destroying an uncommitted writer
// removes the temporary file.
class AtomicFileWriter final : public ByteSink {
 public:
  // Creates "<path>.tmp.<pid>". `label` prefixes error messages ("" = "'<path>'").
  explicit AtomicFileWriter(std::string path, std::string label = "");
  ~AtomicFileWriter() override;
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  // Stages of commit() a caller can observe ("synced": the temporary file is fsync'ed and closed;
  // "renamed": it is at `path`, before the directory fsync). Kill tests cut a write there.
  using StageHook = std::function<void(const char* stage)>;

  void write(const void* p, size_t n) override;  // hashed
  void write_unhashed(const void* p, size_t n);  // e.g. the trailer holding the hash itself
  uint64_t digest() const;                       // XXH3-64 of the hashed bytes so far
  uint64_t bytes_written() const { return written_; }
  // Hands the buffered bytes to the temporary file (write(2), no fsync).
  void flush_to_file() { flush(); }
  // Flush, fsync, close, rename over `path`, fsync the directory. Throws FramedFileError(Io).
  void commit(const StageHook& on_stage = {});
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return tmp_; }

 private:
  void flush();
  std::string path_, tmp_, label_;
  int fd_ = -1;
  void* hash_state_ = nullptr;  // XXH3_state_t
  std::vector<char> buffer_;
  size_t used_ = 0;
  uint64_t written_ = 0;
  bool committed_ = false;
};

// --- framed files ---

constexpr uint64_t kFrameHeaderBytes = 32;
constexpr uint64_t kFrameTrailerBytes = 8;

// The 32 header bytes of a framed file whose body (sections) is `body_bytes` long.
void write_frame_header(ByteSink& out, const char (&magic)[9], uint32_t version, uint64_t body_bytes);
// Appends the trailer (the XXH3-64 of every byte so far) and commits the file.
void finish_framed_file(AtomicFileWriter& out, const AtomicFileWriter::StageHook& on_stage = {});

// Writes a framed file atomically: `write_body` is called twice, first into a CountingSink (to
// size the header's length field), then into the file; both calls must write the same bytes.
void write_framed_file(const std::string& path, const char (&magic)[9], uint32_t version,
                       const std::function<void(ByteSink&)>& write_body, const std::string& label = "");

// A verified framed file in memory.
struct FramedFile {
  uint32_t version = 0;
  uint32_t flags = 0;
  std::string bytes;  // the whole file
  uint64_t body_begin() const { return kFrameHeaderBytes; }
  uint64_t body_end() const { return bytes.size() - kFrameTrailerBytes; }
};

// Reads `path` whole and checks, in order: the magic (BadMagic), size >= header (Truncated),
// the header checksum (Corrupt), min_version <= version <= max_version (UnsupportedVersion),
// the stated length against the size (Truncated / Corrupt "trailing bytes"), the checksum
// (Corrupt). Messages start with `label` ("" = "'<path>'") and say which check failed.
FramedFile read_framed_file(const std::string& path, const char (&magic)[9], uint32_t min_version, uint32_t max_version,
                            const std::string& label = "");

// True when `path` is a readable file whose first 8 bytes are `magic`.
bool file_has_magic(const std::string& path, const char (&magic)[9]);

// --- reading ---

// Bounds-checked reads over bytes [begin, end) of a buffer; every read names what it reads, and
// one that would overrun throws FramedFileError(Corrupt) "<label>: corrupt: <what> overruns ...".
class ByteReader {
 public:
  ByteReader(const char* data, uint64_t begin, uint64_t end, std::string label);
  uint64_t pos() const { return pos_; }  // absolute offset in the buffer
  uint64_t end() const { return end_; }
  uint64_t remaining() const { return end_ - pos_; }
  bool at_end() const { return pos_ == end_; }
  const std::string& label() const { return label_; }

  // Pointer to the next n bytes, then skips them.
  const char* take(uint64_t n, const std::string& what);
  void read(void* dst, uint64_t n, const std::string& what);
  uint8_t u8(const std::string& what);
  uint32_t u32(const std::string& what);
  uint64_t u64(const std::string& what);
  int64_t i64(const std::string& what);
  double f64(const std::string& what);
  std::string str(const std::string& what);  // u32 length + bytes
  // A reader over the next n bytes (a section payload); this one skips past them.
  ByteReader sub(uint64_t n, const std::string& what);
  // Throws Corrupt "<label>: corrupt: <what>".
  [[noreturn]] void fail(const std::string& what) const;

 private:
  const char* data_;
  uint64_t pos_, end_;
  std::string label_;
};

// --- sections ---

// "META" -> its u32 (the 4 bytes in file order).
uint32_t section_tag(const char (&name)[5]);
std::string section_tag_name(uint32_t tag);  // unprintable bytes as '?'

// Writes one section: tag, u64 payload length (from a counting call of `payload`), payload.
void write_section(ByteSink& out, uint32_t tag, const std::function<void(ByteSink&)>& payload);

struct Section {
  uint32_t tag = 0;
  uint64_t offset = 0;  // of the payload, in the file
  ByteReader payload;
};
// Reads the next section header from `body` and returns a reader over its payload (Corrupt when
// its length overruns the body).
Section next_section(ByteReader& body);

// "0x0123456789abcdef"
std::string hex64(uint64_t v);

}  // namespace mf::io
