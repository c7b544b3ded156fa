// Progress line, CSV log (new, resumed, mismatched), non-finite checks, run directory.
#include <doctest/doctest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/parallel.h"
#include "tests/support/temp_dir.h"
#include "nn/training_utils.h"

using namespace mf;
namespace fs = std::filesystem;

namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Everything written to a FILE* so far.
std::string contents(std::FILE* f) {
  std::fflush(f);
  const long end = std::ftell(f);
  std::string s(static_cast<size_t>(end), '\0');
  std::rewind(f);
  const size_t got = std::fread(s.data(), 1, s.size(), f);
  s.resize(got);
  std::fseek(f, 0, SEEK_END);
  return s;
}

// Runs f, expecting a std::runtime_error whose message starts with `prefix`.
template <class F>
void check_throws_starting_with(F&& f, const std::string& prefix) {
  try {
    f();
    FAIL("expected std::runtime_error starting with '" << prefix << "'");
  } catch (const std::runtime_error& e) {
    INFO(e.what());
    CHECK(std::string(e.what()).rfind(prefix, 0) == 0);
  }
}

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

}  // namespace

TEST_CASE("progress: line format, rate and ETA") {
  CHECK(ProgressPrinter::format_duration(5) == "5s");
  CHECK(ProgressPrinter::format_duration(125) == "2m05s");
  CHECK(ProgressPrinter::format_duration(3 * 3600 + 4 * 60 + 5) == "3h04m05s");
  CHECK(ProgressPrinter::format_duration(-1) == "-");
  const std::string line = ProgressPrinter::format_line(1200, 100000, {{"recon", 0.0123}, {"ppl", 312.4}}, 41.7, 2346.0);
  CHECK(line == "step 1200/100000 | recon 0.0123 ppl 312.4 | 41.7 it/s | ETA 39m06s");
  CHECK(ProgressPrinter::format_line(0, 10, {}, 0, -1) == "step 0/10 | - it/s | ETA -");
}

TEST_CASE("progress: not a terminal prints every N steps and the last, a terminal rewrites one line") {
  double fake_time = 100.0;
  ProgressOptions opt;
  opt.clock = [&] { return fake_time; };
  {
    std::FILE* f = std::tmpfile();
    REQUIRE(f);
    opt.tty = false;
    opt.print_every = 10;
    ProgressPrinter p(25, f, opt);
    CHECK_FALSE(p.is_tty());
    p.start(5);  // resumed at step 5
    for (int64_t s = 6; s <= 25; ++s) {
      fake_time += 0.5;  // 2 it/s
      p.update(s, {{"loss", 1.0 / s}});
    }
    p.finish();
    const std::string out = contents(f);
    CHECK(count(out, "\n") == 3);  // steps 10, 20, 25
    CHECK(out.find("step 10/25 | loss 0.1 | 2 it/s | ETA 8s\n") != std::string::npos);
    CHECK(out.find("step 20/25") != std::string::npos);
    CHECK(out.find("step 25/25") != std::string::npos);
    CHECK(out.find('\r') == std::string::npos);
    std::fclose(f);
  }
  {
    std::FILE* f = std::tmpfile();
    REQUIRE(f);
    opt.tty = true;
    opt.min_redraw_seconds = 1.0;
    ProgressPrinter p(8, f, opt);
    p.start(0);
    for (int64_t s = 1; s <= 8; ++s) {
      fake_time += 0.4;
      p.update(s, {});
    }
    p.finish();
    const std::string out = contents(f);
    // Redrawn at most once a second (steps 1, 4, 7) plus the last step, then one newline.
    CHECK(count(out, "\r") == 4);
    CHECK(count(out, "\n") == 1);
    CHECK(out.back() == '\n');
    CHECK(out.find("step 8/8") != std::string::npos);
    std::fclose(f);
  }
}

TEST_CASE("csv log: header, one flushed row per call, resume drops rows after the checkpoint and appends") {
  test::ScopedTempDir dir("mf_nn", "csv");
  const std::string path = dir.file("log.csv");
  {
    CsvLog log(path, {"step", "loss", "lr"});
    for (int s = 1; s <= 5; ++s) {
      log.write_row({double(s), 0.5 / s, 2e-4});
      // Flushed: the file already holds the row while the log is open.
      CHECK(count(read_text(path), "\n") == static_cast<size_t>(s + 1));
    }
    CHECK_THROWS_WITH_AS(log.write_row({1.0}), doctest::Contains("row has 1 values, the header has 3"), std::runtime_error);
  }
  CHECK(read_text(path).rfind("step,loss,lr\n1,0.5,0.0002\n2,0.25,0.0002\n", 0) == 0);
  {
    // A run resumed from the checkpoint at step 3: rows 4 and 5 are dropped, new ones appended.
    CsvLog log(path, {"step", "loss", "lr"}, 3);
    log.write_row({4, 0.125, 1e-5});
  }
  CHECK(read_text(path) == "step,loss,lr\n1,0.5,0.0002\n2,0.25,0.0002\n3,0.166666667,0.0002\n4,0.125,1e-05\n");
  // Resuming with different columns is refused, naming both headers.
  CHECK_THROWS_WITH_AS(CsvLog(path, {"step", "loss"}, 3), doctest::Contains("header is 'step,loss,lr', this run writes 'step,loss'"),
                       std::runtime_error);
  // A fresh (non-resumed) log truncates.
  {
    CsvLog log(path, {"step", "x"});
    log.write_row({1, NAN});
  }
  CHECK(read_text(path) == "step,x\n1,nan\n");
  // Resume with no file yet starts one.
  {
    CsvLog log(dir.file("new.csv"), {"step"}, 10);
    log.write_row({11});
  }
  CHECK(read_text(dir.file("new.csv")) == "step\n11\n");
  CHECK_THROWS_AS(CsvLog(dir.file("bad.csv"), {"a,b"}), std::runtime_error);
  CHECK_THROWS_AS(CsvLog(dir.file("no/such/dir/x.csv"), {"a"}), std::runtime_error);
}

TEST_CASE("check_finite: names the step and the tensor, gradients are named <param>.grad") {
  check_finite(1.0, "loss", 3);
  check_throws_starting_with([] { check_finite(NAN, "loss", 1234); }, "step 1234: non-finite values in loss");
  check_throws_starting_with([] { check_finite(-INFINITY, "loss.commit", 7); }, "step 7: non-finite values in loss.commit");
  Tensor t = Tensor::zeros({4, 5});
  check_finite(t, "z", 1);
  t.data()[13] = INFINITY;
  t.data()[17] = NAN;
  CHECK_THROWS_WITH_AS(check_finite(t, "encoder.out", 99),
                       doctest::Contains("step 99: non-finite values in encoder.out (2 of 20 elements of [4, 5], first at index 13"),
                       std::runtime_error);
  Tensor w = Tensor::zeros({3});
  w.set_requires_grad(true);
  Tensor no_grad_yet = Tensor::zeros({3});
  no_grad_yet.set_requires_grad(true);
  check_finite_gradients({{"w", w}, {"u", no_grad_yet}}, 5);  // no gradients: nothing to check
  Tensor g = Tensor::zeros({3});
  g.data()[1] = NAN;
  w.impl()->grad = g.impl_ptr();
  check_throws_starting_with([&] { check_finite_gradients({{"u", no_grad_yet}, {"decoder.0.weight", w}}, 42); },
                             "step 42: non-finite values in decoder.0.weight.grad");
}

TEST_CASE("count_non_finite: every float class, awkward sizes, 1 and 2 threads") {
  const int saved = num_threads();
  for (int64_t n : {1, 7, 17, 1000, 100003}) {
    std::vector<float> x(static_cast<size_t>(n), 1.0f);
    for (int64_t i = 0; i < n; i += 97) {
      const int kind = static_cast<int>((i / 97) % 5);
      x[static_cast<size_t>(i)] = kind == 0 ? NAN : kind == 1 ? INFINITY : kind == 2 ? -INFINITY : kind == 3 ? 1e38f : -0.0f;
    }
    if (n > 1) x[static_cast<size_t>(n - 2)] = 1e-45f;  // denormal: finite
    int64_t expect = 0;
    for (float v : x) expect += !std::isfinite(v);
    for (int threads : {1, 2}) {
      set_num_threads(threads);
      CHECK(count_non_finite(x.data(), n) == expect);
    }
  }
  set_num_threads(saved);
}

TEST_CASE("run_dir: creates the layout and finds the checkpoint to resume from") {
  test::ScopedTempDir dir("mf_nn", "rundir");
  RunDir run(dir.file("runs/vq-human/"));
  CHECK(run.path() == dir.file("runs/vq-human"));
  CHECK(fs::is_directory(run.checkpoint_dir()));
  CHECK(run.log_csv() == dir.file("runs/vq-human/log.csv"));
  CHECK(run.config_json() == dir.file("runs/vq-human/config.json"));
  CHECK(run.checkpoint(1200) == dir.file("runs/vq-human/checkpoints/step_00001200.mfckpt"));
  CHECK_FALSE(run.find_resume_checkpoint().has_value());
  std::ofstream(run.checkpoint(200)) << "x";
  std::ofstream(run.checkpoint(1000)) << "x";
  std::ofstream(run.checkpoint(5000) + ".tmp.123") << "x";  // a dead writer's temp file
  CHECK(run.find_resume_checkpoint().value() == run.checkpoint(1000));
  std::ofstream(run.latest_checkpoint()) << "x";
  CHECK(run.find_resume_checkpoint().value() == run.latest_checkpoint());
  // A file in the way of the directory.
  std::ofstream(dir.file("plainfile")) << "x";
  CHECK_THROWS_AS(RunDir(dir.file("plainfile")), std::runtime_error);
  CHECK_THROWS_AS(RunDir(""), std::invalid_argument);
}
