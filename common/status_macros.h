// Early-return helpers for absl::Status / absl::StatusOr; this Abseil
// (20220623) ships neither RETURN_IF_ERROR nor ASSIGN_OR_RETURN.
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define TR_CONCAT_INNER(a, b) a##b
#define TR_CONCAT(a, b) TR_CONCAT_INNER(a, b)

#define TR_RETURN_IF_ERROR(expr)             \
  do {                                       \
    ::absl::Status tr_status_ = (expr);      \
    if (!tr_status_.ok()) return tr_status_; \
  } while (0)

#define TR_ASSIGN_OR_RETURN_IMPL(var, lhs, expr) \
  auto var = (expr);                             \
  if (!var.ok()) return std::move(var).status(); \
  lhs = std::move(var).value()

#define TR_ASSIGN_OR_RETURN(lhs, expr) \
  TR_ASSIGN_OR_RETURN_IMPL(TR_CONCAT(tr_statusor_, __LINE__), lhs, expr)
