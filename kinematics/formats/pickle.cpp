// PickleDict: a dict of plain values and float64 arrays as a protocol-3 pickle (see pickle.h).
#include "kinematics/formats/pickle.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "core/binary_io.h"
#include "kinematics/formats/npz.h"

namespace mf::kin {

namespace {

// Opcodes (CPython Lib/pickle.py names).
constexpr char PROTO = '\x80', STOP = '.', MARK = '(', EMPTY_DICT = '}', SETITEMS = 'u', EMPTY_LIST = ']',
               APPENDS = 'e', SETITEM = 's', APPEND = 'a', BINUNICODE = 'X', BININT = 'J', BININT1 = 'K', BININT2 = 'M', LONG1 = '\x8a',
               BINFLOAT = 'G', NONE = 'N', GLOBAL = 'c', TUPLE = 't', EMPTY_TUPLE = ')', TUPLE1 = '\x85',
               TUPLE2 = '\x86', TUPLE3 = '\x87', SHORT_BINBYTES = 'C', BINBYTES = 'B', REDUCE = 'R', BUILD = 'b',
               NEWTRUE = '\x88', NEWFALSE = '\x89';

void put_le(std::string& out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

void put_str(std::string& out, const std::string& s, const std::string& what) {
  utf8_to_utf32(s, "PickleDict: " + what);  // validates (throws std::invalid_argument)
  if (s.size() > std::numeric_limits<uint32_t>::max()) throw std::invalid_argument("PickleDict: " + what + ": string over 4 GiB");
  out.push_back(BINUNICODE);
  put_le(out, s.size(), 4);
  out += s;
}

// The shortest of BININT1 / BININT2 / BININT / LONG1 for v, as CPython's pickler chooses.
void put_int(std::string& out, int64_t v) {
  if (v >= 0 && v <= 0xFF) {
    out.push_back(BININT1);
    put_le(out, static_cast<uint64_t>(v), 1);
  } else if (v >= 0 && v <= 0xFFFF) {
    out.push_back(BININT2);
    put_le(out, static_cast<uint64_t>(v), 2);
  } else if (v >= std::numeric_limits<int32_t>::min() && v <= std::numeric_limits<int32_t>::max()) {
    out.push_back(BININT);
    put_le(out, static_cast<uint64_t>(static_cast<uint32_t>(static_cast<int32_t>(v))), 4);
  } else {  // LONG1: the fewest bytes of little-endian two's complement that hold v
    int n = 5;
    while (n < 8 && (v < -(int64_t(1) << (8 * n - 1)) || v >= (int64_t(1) << (8 * n - 1)))) ++n;
    out.push_back(LONG1);
    out.push_back(static_cast<char>(n));
    put_le(out, static_cast<uint64_t>(v), n);
  }
}

void put_global(std::string& out, const char* module, const char* name) {
  out.push_back(GLOBAL);
  out += module;
  out.push_back('\n');
  out += name;
  out.push_back('\n');
}

void put_bytes(std::string& out, const void* p, uint64_t n) {
  if (n < 256) {
    out.push_back(SHORT_BINBYTES);
    put_le(out, n, 1);
  } else {
    out.push_back(BINBYTES);
    put_le(out, n, 4);
  }
  out.append(static_cast<const char*>(p), n);
}

}  // namespace

void PickleDict::add_key(const std::string& key) {
  if (std::find(keys_.begin(), keys_.end(), key) != keys_.end()) throw std::invalid_argument("PickleDict: duplicate key '" + key + "'");
  keys_.push_back(key);
  item_begin_.push_back(items_.size());
  put_str(items_, key, "key '" + key + "'");
}

void PickleDict::add_none(const std::string& key) {
  add_key(key);
  items_.push_back(NONE);
}

void PickleDict::add_int(const std::string& key, int64_t value) {
  add_key(key);
  put_int(items_, value);
}

// BINFLOAT: 8 bytes, IEEE 754 binary64, big-endian.
void PickleDict::add_float(const std::string& key, double value) {
  add_key(key);
  uint64_t bits;
  std::memcpy(&bits, &value, 8);
  items_.push_back(BINFLOAT);
  for (int i = 7; i >= 0; --i) items_.push_back(static_cast<char>((bits >> (8 * i)) & 0xFF));
}

void PickleDict::add_string(const std::string& key, const std::string& value) {
  add_key(key);
  put_str(items_, value, "value of '" + key + "'");
}

void PickleDict::add_strings(const std::string& key, const std::vector<std::string>& values) {
  add_key(key);
  items_.push_back(EMPTY_LIST);
  if (values.empty()) return;
  if (values.size() > 1) items_.push_back(MARK);
  for (const std::string& v : values) put_str(items_, v, "an element of '" + key + "'");
  items_.push_back(values.size() > 1 ? APPENDS : APPEND);  // as CPython batches them
}

// _reconstruct(ndarray, (0,), b'b'), then BUILD with (1, shape, dtype('<f8'), False, data).
void PickleDict::add_array(const std::string& key, const double* data, const std::vector<int64_t>& shape) {
  uint64_t count = 1;
  for (int64_t d : shape) {
    if (d < 0) throw std::invalid_argument("PickleDict: '" + key + "': negative dimension " + std::to_string(d));
    count *= static_cast<uint64_t>(d);
  }
  if (count > std::numeric_limits<uint32_t>::max() / 8)
    throw std::invalid_argument("PickleDict: '" + key + "': array over 4 GiB (BINBYTES holds at most 4 GiB)");
  add_key(key);
  std::string& o = items_;
  put_global(o, "numpy.core.multiarray", "_reconstruct");
  put_global(o, "numpy", "ndarray");
  put_int(o, 0);
  o.push_back(TUPLE1);
  put_bytes(o, "b", 1);
  o.push_back(TUPLE3);
  o.push_back(REDUCE);
  o.push_back(MARK);  // the state tuple
  put_int(o, 1);      // version
  if (shape.empty()) {
    o.push_back(EMPTY_TUPLE);
  } else {
    if (shape.size() > 3) o.push_back(MARK);
    for (int64_t d : shape) put_int(o, d);
    o.push_back(shape.size() == 1 ? TUPLE1 : shape.size() == 2 ? TUPLE2 : shape.size() == 3 ? TUPLE3 : TUPLE);
  }
  put_global(o, "numpy", "dtype");
  put_str(o, "f8", "dtype");
  o.push_back(NEWFALSE);  // align
  o.push_back(NEWTRUE);   // copy
  o.push_back(TUPLE3);
  o.push_back(REDUCE);
  o.push_back(MARK);  // dtype state: version 3, byte order, subarray, names, fields, elsize, alignment, flags
  put_int(o, 3);
  put_str(o, "<", "dtype");
  o.push_back(NONE);
  o.push_back(NONE);
  o.push_back(NONE);
  put_int(o, -1);
  put_int(o, -1);
  put_int(o, 0);
  o.push_back(TUPLE);
  o.push_back(BUILD);
  o.push_back(NEWFALSE);  // not Fortran order
  std::string raw;
  raw.reserve(count * 8);
  for (uint64_t i = 0; i < count; ++i) {  // little-endian whatever the host
    uint64_t bits;
    std::memcpy(&bits, data + i, 8);
    put_le(raw, bits, 8);
  }
  put_bytes(o, raw.data(), raw.size());
  o.push_back(TUPLE);
  o.push_back(BUILD);
}

std::string PickleDict::bytes() const {
  std::string out;
  out.push_back(PROTO);
  out.push_back(3);
  out.push_back(EMPTY_DICT);
  // batched as CPython does: up to 1000 pairs per MARK ... SETITEMS, a lone pair SETITEM
  for (size_t k = 0; k < keys_.size(); k += 1000) {
    const size_t n = std::min<size_t>(1000, keys_.size() - k);
    const size_t end = k + n < keys_.size() ? item_begin_[k + n] : items_.size();
    if (n > 1) out.push_back(MARK);
    out.append(items_, item_begin_[k], end - item_begin_[k]);
    out.push_back(n > 1 ? SETITEMS : SETITEM);
  }
  out.push_back(STOP);
  return out;
}

void write_pickle(const std::string& path, const PickleDict& d) {
  const std::string b = d.bytes();
  io::AtomicFileWriter w(path);
  w.write(b.data(), b.size());
  w.commit();
}

}  // namespace mf::kin
