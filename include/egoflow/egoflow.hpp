#pragma once
// Umbrella header: the whole egoflow core (Eigen only, no I/O).
#include "egoflow/version.hpp"
#include "egoflow/status.hpp"
#include "egoflow/span.hpp"
#include "egoflow/geometry/se2.hpp"
#include "egoflow/field/motion_field.hpp"
#include "egoflow/solvers/procrustes.hpp"
#include "egoflow/robust/random.hpp"
#include "egoflow/robust/estimators.hpp"
#include "egoflow/robust/ransac.hpp"
#include "egoflow/robust/fit_field.hpp"
