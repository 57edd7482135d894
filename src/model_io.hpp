// Loading the Pinocchio model from its text archive, which bracing/problem.py's
// Problem.to_native() writes (Model.saveToString); the Boost serialization headers are heavy,
// they stay in model_io.cpp. (The Python engine holds the pin.Model itself.)
#pragma once

#include <memory>
#include <string>

#include <pinocchio/multibody/fwd.hpp>

namespace bracing {

//! model <- Pinocchio's text archive (Model.saveToString in Python); throws std::invalid_argument.
void load_model_text(pinocchio::Model& model, const std::string& text);

//! The model of a text archive, parsed once per process for the same text: the last few are kept
//! (keyed by the exact text) and shared read-only by every run that needs them, each run with its
//! own Pinocchio Data (a sweep or a batch of runs of one robot parses it once). Thread-safe.
std::shared_ptr<const pinocchio::Model> shared_model(const std::string& text);

}  // namespace bracing
