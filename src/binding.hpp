// What the two files of the binding share: module.cpp (the module bracing._native: run and the
// table that reads a Problem) and probes.cpp (its submodule bracing._native.probes, the debug
// entry points of the tests). The Python side is bracing/engines/native.py and probes.py.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "problem.hpp"

namespace bracing {

namespace nb = nanobind;

//! A bad input: the one-line message reaches Python as ValueError (InvalidParameter there).
[[noreturn]] inline void fail(const std::string& message) {
  throw std::invalid_argument(message);
}

//! The Problem of a Problem.to_native() dict, read by the field table of module.cpp and checked
//! (Problem::finish); throws std::invalid_argument with a one-line message naming the field.
std::unique_ptr<Problem> parse_problem(const nb::dict& d);

//! Adds the debug entry points to ``m`` (probes.cpp).
void add_probes(nb::module_& m);

//! A numpy array that owns ``data`` (row-major, of the given shape).
template <class T>
nb::object numpy(std::vector<T>&& data, std::vector<size_t> shape) {
  auto* heap = new std::vector<T>(std::move(data));
  if (heap->empty()) heap->reserve(1);
  nb::capsule owner(heap, [](void* ptr) noexcept { delete static_cast<std::vector<T>*>(ptr); });
  return nb::cast(nb::ndarray<nb::numpy, T>(heap->data(), shape.size(), shape.data(), owner));
}

inline nb::object numpy(const Vec& v) {
  return numpy(std::vector<double>(v.data(), v.data() + v.size()), {static_cast<size_t>(v.size())});
}

inline nb::object numpy(const Mat& M) {
  std::vector<double> data(static_cast<std::size_t>(M.size()));
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      data.data(), M.rows(), M.cols()) = M;
  return numpy(std::move(data), {static_cast<size_t>(M.rows()), static_cast<size_t>(M.cols())});
}

}  // namespace bracing
