#include "fvl/data/npz.hpp"

#include <zip.h>

#include <cstring>
#include <limits>
#include <memory>
#include <regex>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"

namespace fvl {
namespace fs = std::filesystem;

static_assert(std::endian::native == std::endian::little, "fvl's .npy I/O assumes a little-endian host");

std::int64_t NpyArray::numel() const {
  std::int64_t n = 1;
  // Saturates instead of overflowing: a shape read from a file may claim any size; decode_npy
  // refuses one whose elements are not all in the file, and a saturated count never is.
  for (auto d : shape)
    if (d < 0 || __builtin_mul_overflow(n, d, &n)) return std::numeric_limits<std::int64_t>::max();
  return n;
}

std::size_t NpyArray::item_size() const {
  if (dtype == "<f4" || dtype == "<i4") return 4;
  if (dtype == "<f8" || dtype == "<i8") return 8;
  if (dtype == "|u1" || dtype == "|b1") return 1;
  return 0;
}

std::vector<double> NpyArray::to_doubles(const std::string& where) const {
  const auto n = static_cast<std::size_t>(numel());
  if (item_size() == 0) throw InputError(where, "unsupported dtype '" + dtype + "'");
  if (n > bytes.size() / item_size())
    throw InputError(where, "array of " + std::to_string(n) + " elements holds only " + std::to_string(bytes.size()) + " bytes");
  std::vector<double> out(n);
  auto convert = [&](auto tag) {
    using T = decltype(tag);
    for (std::size_t i = 0; i < n; ++i) {
      T v;
      std::memcpy(&v, bytes.data() + i * sizeof(T), sizeof(T));
      out[i] = static_cast<double>(v);
    }
  };
  if (dtype == "<f4") convert(float{});
  else if (dtype == "<f8") convert(double{});
  else if (dtype == "<i4") convert(std::int32_t{});
  else if (dtype == "<i8") convert(std::int64_t{});
  else if (dtype == "|u1" || dtype == "|b1") convert(std::uint8_t{});
  else throw InputError(where, "unsupported dtype '" + dtype + "'");
  return out;
}

namespace {
template <typename T>
NpyArray make_array(const std::vector<T>& values, std::vector<std::int64_t> shape, const char* dtype) {
  NpyArray a;
  a.dtype = dtype;
  a.shape = std::move(shape);
  a.bytes.resize(values.size() * sizeof(T));
  if (!values.empty()) std::memcpy(a.bytes.data(), values.data(), a.bytes.size());
  return a;
}
}  // namespace

NpyArray NpyArray::from_floats(const std::vector<float>& v, std::vector<std::int64_t> s) { return make_array(v, std::move(s), "<f4"); }
NpyArray NpyArray::from_doubles(const std::vector<double>& v, std::vector<std::int64_t> s) { return make_array(v, std::move(s), "<f8"); }
NpyArray NpyArray::from_int64(const std::vector<std::int64_t>& v, std::vector<std::int64_t> s) { return make_array(v, std::move(s), "<i8"); }
NpyArray NpyArray::from_uint8(const std::vector<std::uint8_t>& v, std::vector<std::int64_t> s) { return make_array(v, std::move(s), "|u1"); }

std::string encode_npy(const NpyArray& a) {
  // Python tuple syntax: "()", "(5,)", "(3, 4)".
  std::string shape = "(";
  for (std::size_t i = 0; i < a.shape.size(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape[i]);
  shape += a.shape.size() == 1 ? ",)" : ")";
  std::string header = "{'descr': '" + a.dtype + "', 'fortran_order': False, 'shape': " + shape + ", }";
  // Version 1.0: magic (6) + version (2) + header length (2) + header, padded to 64 bytes with '\n' last.
  const std::size_t unpadded = 10 + header.size() + 1;
  header += std::string((64 - unpadded % 64) % 64, ' ') + "\n";
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  const auto len = static_cast<std::uint16_t>(header.size());
  out += static_cast<char>(len & 0xff);
  out += static_cast<char>(len >> 8);
  out += header;
  out.append(a.bytes.data(), a.bytes.size());
  return out;
}

NpyArray decode_npy(const std::string& b, const std::string& where) {
  if (b.size() < 10 || b.compare(0, 6, "\x93NUMPY") != 0) throw InputError(where, "not a .npy array (bad magic)");
  const int major = static_cast<unsigned char>(b[6]);
  std::size_t header_len, offset;
  if (major == 1) {
    header_len = static_cast<unsigned char>(b[8]) | (static_cast<std::size_t>(static_cast<unsigned char>(b[9])) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) throw InputError(where, "truncated .npy header");
    header_len = 0;
    for (int i = 0; i < 4; ++i) header_len |= static_cast<std::size_t>(static_cast<unsigned char>(b[8 + i])) << (8 * i);
    offset = 12;
  } else {
    throw InputError(where, ".npy format version " + std::to_string(major) + " is not supported");
  }
  if (b.size() < offset + header_len) throw InputError(where, "truncated .npy header");
  const std::string header = b.substr(offset, header_len);
  static const std::regex descr_re(R"('descr'\s*:\s*'([^']*)')");
  static const std::regex order_re(R"('fortran_order'\s*:\s*(True|False))");
  static const std::regex shape_re(R"('shape'\s*:\s*\(([^)]*)\))");
  std::smatch m;
  NpyArray a;
  if (!std::regex_search(header, m, descr_re)) throw InputError(where, "npy header has no 'descr'");
  a.dtype = m[1];
  if (a.dtype == "<u1") a.dtype = "|u1";
  if (!std::regex_search(header, m, order_re)) throw InputError(where, "npy header has no 'fortran_order'");
  if (m[1] == "True") throw InputError(where, "Fortran-order arrays are not supported; save with np.ascontiguousarray");
  if (!std::regex_search(header, m, shape_re)) throw InputError(where, "npy header has no 'shape'");
  const std::string dims = m[1];
  static const std::regex num_re(R"(\d+)");
  for (auto it = std::sregex_iterator(dims.begin(), dims.end(), num_re); it != std::sregex_iterator(); ++it) {
    // A dimension beyond int64 (stoll's out_of_range) cannot be in a file either.
    if (it->length() > 18) throw InputError(where, "npy shape (" + dims.substr(0, 80) + ") is too large");
    a.shape.push_back(std::stoll(it->str()));
  }
  if (a.item_size() == 0) throw InputError(where, "unsupported dtype '" + a.dtype + "' (use float32, float64, int32, int64)");
  // The header's shape is only a claim: the bytes it needs must all be there before any is
  // allocated (a header of 10^12 rows in a small file is an error, not a 10^12-row allocation).
  const std::size_t data_at = offset + header_len;
  const std::size_t have = b.size() - data_at;
  const std::int64_t n = a.numel();
  if (static_cast<std::uint64_t>(n) > have / a.item_size())
    throw InputError(where, "truncated array data: shape (" + dims.substr(0, 80) + ") needs " + std::to_string(n) +
                                " elements of " + std::to_string(a.item_size()) + " bytes, the array has " +
                                std::to_string(have) + " bytes");
  const std::size_t need = static_cast<std::size_t>(n) * a.item_size();
  a.bytes.assign(b.begin() + static_cast<std::ptrdiff_t>(data_at), b.begin() + static_cast<std::ptrdiff_t>(data_at + need));
  return a;
}

namespace {
constexpr zip_uint16_t kDosTime = 0;                           // 00:00:00
constexpr zip_uint16_t kDosDate = (0 << 9) | (1 << 5) | 1;    // 1980-01-01 (years since 1980, month, day)

std::string zip_error_text(int code) {
  zip_error_t e;
  zip_error_init_with_code(&e, code);
  std::string s = zip_error_strerror(&e);
  zip_error_fini(&e);
  return s;
}
}  // namespace

void write_npz(const fs::path& path, const NpzArchive& arrays) {
  if (!path.parent_path().empty()) fs::create_directories(path.parent_path());
  const fs::path temp = temp_path_beside(path);
  int err = 0;
  zip_t* z = zip_open(temp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
  if (!z) throw InputError(path.string(), "cannot create archive: " + zip_error_text(err));
  // libzip reads the buffers when the archive is closed, so they must outlive zip_close.
  std::vector<std::string> payloads;
  payloads.reserve(arrays.size());
  auto fail = [&](const std::string& msg) {
    zip_discard(z);
    std::error_code ec;
    fs::remove(temp, ec);
    throw InputError(path.string(), msg);
  };
  for (const auto& [key, array] : arrays) {
    payloads.push_back(encode_npy(array));
    zip_source_t* src = zip_source_buffer(z, payloads.back().data(), payloads.back().size(), 0);
    if (!src) fail("cannot add '" + key + "': " + zip_strerror(z));
    const zip_int64_t idx = zip_file_add(z, (key + ".npy").c_str(), src, ZIP_FL_OVERWRITE | ZIP_FL_ENC_UTF_8);
    if (idx < 0) {
      zip_source_free(src);
      fail("cannot add '" + key + "': " + zip_strerror(z));
    }
    zip_set_file_compression(z, static_cast<zip_uint64_t>(idx), ZIP_CM_STORE, 0);
    // A fixed entry time (1980-01-01 00:00, the earliest DOS time, as numpy's savez writes), not
    // the time of writing: identical arrays give identical bytes, so sharded and repeated runs
    // can be compared file by file. DOS fields directly, so no time zone enters.
    if (zip_file_set_dostime(z, static_cast<zip_uint64_t>(idx), kDosTime, kDosDate, 0) != 0)
      fail("cannot set the time of '" + key + "': " + zip_strerror(z));
  }
  if (zip_close(z) != 0) fail(std::string("cannot write archive: ") + zip_strerror(z));
  commit_file(temp, path);
}

NpzArchive read_npz(const fs::path& path) {
  if (!fs::exists(path)) throw InputError(path.string(), "file does not exist");
  int err = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err);
  if (!z) throw InputError(path.string(), "not a readable .npz archive (truncated or corrupt?): " + zip_error_text(err));
  std::unique_ptr<zip_t, decltype(&zip_discard)> guard(z, &zip_discard);
  const std::uint64_t file_size = fs::file_size(path);
  NpzArchive out;
  const zip_int64_t n = zip_get_num_entries(z, 0);
  for (zip_int64_t i = 0; i < n; ++i) {
    zip_stat_t st;
    if (zip_stat_index(z, static_cast<zip_uint64_t>(i), 0, &st) != 0) throw InputError(path.string(), "corrupt archive entry");
    if (!(st.valid & ZIP_STAT_NAME) || !st.name) throw InputError(path.string(), "corrupt archive entry without a name");
    std::string name = st.name;
    const std::string where = path.string() + ":" + name;
    // The sizes are the archive's claim: an entry cannot hold more than its compressed bytes
    // (all inside the file) expand to, at most 1032:1 for deflate, equal for stored entries.
    if (!(st.valid & ZIP_STAT_SIZE) || !(st.valid & ZIP_STAT_COMP_SIZE) || st.comp_size > file_size ||
        st.size > (st.comp_method == ZIP_CM_STORE ? st.comp_size : st.comp_size * 1032 + 1024))
      throw InputError(where, "corrupt archive entry: it claims " + std::to_string(st.size) + " bytes from " +
                                  std::to_string(st.comp_size) + " stored in a file of " + std::to_string(file_size));
    zip_file_t* f = zip_fopen_index(z, static_cast<zip_uint64_t>(i), 0);
    if (!f) throw InputError(where, std::string("cannot open entry: ") + zip_strerror(z));
    std::string bytes(st.size, '\0');
    const zip_int64_t got = zip_fread(f, bytes.data(), st.size);
    zip_fclose(f);
    if (got < 0 || static_cast<zip_uint64_t>(got) != st.size) throw InputError(where, "truncated archive entry");
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".npy") == 0) name.resize(name.size() - 4);
    out[name] = decode_npy(bytes, where);
  }
  return out;
}

}  // namespace fvl
