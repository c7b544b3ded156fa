// Headless Chromium runs (headless_chromium.h).
#include "viz/headless_chromium.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <sys/wait.h>
#include <vector>

namespace mf::viz {

namespace fs = std::filesystem;

namespace {

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// A fresh folder under the temp dir, removed when this goes out of scope.
struct TempDir {
  fs::path path;
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "mf-chromium-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("headless chromium: cannot create a profile folder in " + fs::temp_directory_path().string());
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

// Runs the browser with `args` after the common flags; returns stdout. Throws on failure.
std::string run_chromium(const std::string& browser, const std::string& args, const ChromiumOptions& o) {
  TempDir profile;
  const fs::path err = profile.path / "stderr.txt";
  std::string cmd = "timeout -k 5 " + std::to_string(o.timeout_s) + " " + shell_quote(browser) +
                    " --headless --disable-gpu --use-angle=swiftshader --enable-unsafe-swiftshader --no-first-run --no-default-browser-check --disable-extensions"
                    " --disable-dev-shm-usage --hide-scrollbars --mute-audio" +
                    std::string(geteuid() == 0 ? " --no-sandbox" : "") +
                    " --user-data-dir=" + shell_quote((profile.path / "profile").string()) +
                    " --virtual-time-budget=" + std::to_string(o.virtual_time_ms) + " " + args + " 2> " +
                    shell_quote(err.string());
  std::FILE* p = popen(cmd.c_str(), "r");
  if (!p) throw std::runtime_error("headless chromium: cannot start '" + browser + "'");
  std::string out;
  char buf[65536];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  const int status = pclose(p);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code != 0) {
    std::string tail = read_file(err);
    if (tail.size() > 1500) tail = "..." + tail.substr(tail.size() - 1500);
    throw std::runtime_error("headless chromium: '" + browser + "' " +
                             (code == 124 || code == 137 ? "timed out after " + std::to_string(o.timeout_s) + " s"
                                                         : "exited with status " + std::to_string(code)) +
                             "; its error output ends:\n" + tail);
  }
  return out;
}

bool executable(const fs::path& p) { return access(p.c_str(), X_OK) == 0 && fs::is_regular_file(p); }

}  // namespace

std::string find_chromium() {
  if (const char* env = std::getenv("MF_CHROMIUM"); env && *env) return env;
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin:/bin");
  std::vector<std::string> folders;
  for (std::string d; std::getline(dirs, d, ':');)
    if (!d.empty()) folders.push_back(d);
  for (const char* name : {"chromium", "chromium-browser", "google-chrome", "google-chrome-stable"})
    for (const std::string& d : folders)
      if (executable(fs::path(d) / name)) return (fs::path(d) / name).string();
  return "";
}

std::string file_url(const std::string& path, const std::string& query) {
  std::string url = "file://";
  for (char c : fs::absolute(path).string()) {
    if (c == ' ') url += "%20";
    else if (c == '#') url += "%23";
    else if (c == '?') url += "%3F";
    else if (c == '%') url += "%25";
    else url += c;
  }
  return query.empty() ? url : url + "?" + query;
}

std::string chromium_dump_dom(const std::string& browser, const std::string& url, const ChromiumOptions& o) {
  return run_chromium(browser, "--dump-dom " + shell_quote(url), o);
}

void chromium_screenshot(const std::string& browser, const std::string& url, const std::string& png_path,
                         const ChromiumOptions& o) {
  std::error_code ec;
  fs::remove(png_path, ec);
  run_chromium(browser,
               "--window-size=" + std::to_string(o.width) + "," + std::to_string(o.height) +
                   " --screenshot=" + shell_quote(fs::absolute(png_path).string()) + " " + shell_quote(url),
               o);
  if (!fs::is_regular_file(png_path)) throw std::runtime_error("headless chromium: no screenshot was written to " + png_path);
}

std::string element_text_by_id(const std::string& html, const std::string& id) {
  const std::string key = "id=\"" + id + "\"";
  const size_t at = html.find(key);
  if (at == std::string::npos) return "";
  const size_t open_end = html.find('>', at);
  if (open_end == std::string::npos) return "";
  const size_t close = html.find('<', open_end);
  return html.substr(open_end + 1, (close == std::string::npos ? html.size() : close) - open_end - 1);
}

std::vector<std::string> panel_renders(const std::string& html) {
  std::vector<std::string> out;
  const std::string key = "data-render=\"";
  for (size_t at = html.find(key); at != std::string::npos; at = html.find(key, at + 1)) {
    const size_t tag = html.rfind('<', at);
    const size_t cls = html.find("class=\"panel\"", tag);
    if (tag == std::string::npos || cls == std::string::npos || cls > html.find('>', tag)) continue;
    const size_t end = html.find('"', at + key.size());
    if (end == std::string::npos) break;
    out.push_back(html.substr(at + key.size(), end - at - key.size()));
  }
  return out;
}

ViewerCheck check_viewer_page(const std::string& browser, const std::string& page_path, const std::string& screenshot_path,
                              const ChromiumOptions& o) {
  const auto frame_of = [&](const std::string& dom, const std::string& what) {
    const std::string t = element_text_by_id(dom, "frame");
    char* end = nullptr;
    const long v = std::strtol(t.c_str(), &end, 10);
    if (t.empty() || end != t.c_str() + t.size())
      throw std::runtime_error("viewer check (" + what + "): " + page_path + ": no numeric id=\"frame\" element in the DOM (found '" + t + "')");
    return v;
  };
  ViewerCheck c;
  // The clock check draws no robot (robot=0): SwiftShader renders every frame of a meshed robot
  // on the CPU (T1: 40 s of wall time for 3 s of play on the loaded 2-core machine, 15 s
  // without); the robots are drawn in the screenshots.
  const std::string dom = chromium_dump_dom(browser, file_url(page_path, "autoplay=1&robot=0&shadow=0"), o);
  c.played_frame = frame_of(dom, "playing");
  c.panel_render = panel_renders(dom);
  const bool webgl = std::find(c.panel_render.begin(), c.panel_render.end(), "webgl") != c.panel_render.end();
  c.screenshot_path = screenshot_path;
  if (!webgl) {
    chromium_screenshot(browser, file_url(page_path, "autoplay=1"), screenshot_path, o);
    c.screenshot = image_stats(read_png(screenshot_path));
    return c;
  }
  const std::string still = "autoplay=0&frame=" + std::to_string(std::max(0L, c.played_frame)) + "&shadow=0";
  chromium_screenshot(browser, file_url(page_path, still), screenshot_path, o);
  fs::path empty = screenshot_path;
  empty.replace_filename(empty.stem().string() + "-empty" + empty.extension().string());
  c.empty_screenshot_path = empty.string();
  chromium_screenshot(browser, file_url(page_path, still + "&robot=0"), c.empty_screenshot_path, o);
  const RgbaImage with = read_png(screenshot_path), without = read_png(c.empty_screenshot_path);
  c.screenshot = image_stats(with);
  const int n = std::max<int>(1, static_cast<int>(c.panel_render.size()));
  for (int i = 0; i < n; ++i)
    c.silhouette.push_back(image_difference(with, without, i * with.width / n, 0, (i + 1) * with.width / n, with.height));
  return c;
}

}  // namespace mf::viz
