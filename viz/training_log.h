// A training run's log.csv as numbers (the CsvLog of nn/training_utils.h: a header of column
// names, then one row of numbers per logged step; train-vq writes step, lr, loss, recon,
// commit, position, perplexity, codes_used, grad_norm; train-flow step, lr, loss, l_fm, l_feat,
// coupling_cost, condition, grad_norm). Read for plotting; any column set is accepted.
#pragma once
#include <string>
#include <vector>

namespace mf::viz {

struct TrainingLog {
  std::string path;
  std::vector<std::string> columns;        // header, in file order
  std::vector<std::vector<double>> rows;   // [rows][columns]; "nan"/"inf" fields read as such
  int column(const std::string& name) const;  // index, -1 if absent
  std::vector<double> values(int column) const;  // one column over the rows
};

// Throws std::runtime_error("<path>: ...") when the file is missing or empty, and
// "<path> line N: ..." for an empty or duplicate column name, a row with the wrong number of
// fields, or a field that is not a number. A file with a header and no rows is an error too
// (nothing to plot). Blank lines are skipped; a trailing '\r' is dropped.
TrainingLog read_training_log(const std::string& path);

}  // namespace mf::viz
