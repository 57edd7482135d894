// Loading the Pinocchio model from its text archive, which bracing/problem.py's
// Problem.to_native() writes (Model.saveToString); the Boost serialization headers are heavy,
// they stay in model_io.cpp. (The Python engine holds the pin.Model itself.)
#pragma once

#include <string>

#include <pinocchio/multibody/fwd.hpp>

namespace bracing {

//! model <- Pinocchio's text archive (Model.saveToString in Python); throws std::invalid_argument.
void load_model_text(pinocchio::Model& model, const std::string& text);

}  // namespace bracing
