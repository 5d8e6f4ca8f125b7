// TransferFunction: validation messages and piecewise-linear, clamped evaluation.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "tensorhap/fem/image.h"
#include "tensorhap/util/error.h"

namespace {

using tensorhap::InputError;
using tensorhap::fem::TransferFunction;
using P = TransferFunction::Point;

std::string error_of(std::vector<P> points, const std::string& where = "scene.toml: material.image.transfer") {
  try {
    TransferFunction t(std::move(points), where);
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError";
  return "";
}

TEST(Transfer, Validation) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const P a{0, 1000, 0.3}, b{100, 3000, 0.45};
  EXPECT_EQ(error_of({}), "scene.toml: material.image.transfer: needs at least one point (grey, E, nu)");
  EXPECT_EQ(error_of({a, b, {200, 5000, 0.5}}), "scene.toml: material.image.transfer[2]: nu = 0.5 must be < 0.5");
  EXPECT_EQ(error_of({a, {200, 5000, 0.7}}), "scene.toml: material.image.transfer[1]: nu = 0.7 must be < 0.5");
  EXPECT_EQ(error_of({{0, 1000, -1}}), "scene.toml: material.image.transfer[0]: nu = -1 must be > -1");
  EXPECT_EQ(error_of({{0, 1000, nan}}), "scene.toml: material.image.transfer[0]: nu = nan must be finite");
  EXPECT_EQ(error_of({a, {200, 0, 0.3}}), "scene.toml: material.image.transfer[1]: E = 0 must be > 0");
  EXPECT_EQ(error_of({{0, -5, 0.3}}), "scene.toml: material.image.transfer[0]: E = -5 must be > 0");
  EXPECT_EQ(error_of({{0, inf, 0.3}}), "scene.toml: material.image.transfer[0]: E = inf must be finite");
  EXPECT_EQ(error_of({{0, nan, 0.3}}), "scene.toml: material.image.transfer[0]: E = nan must be finite");
  EXPECT_EQ(error_of({a, b, {100, 5000, 0.3}}),
            "scene.toml: material.image.transfer[2]: grey = 100 must be > the previous point's grey 100 (grey levels "
            "strictly increasing)");
  EXPECT_EQ(error_of({b, a}),
            "scene.toml: material.image.transfer[1]: grey = 0 must be > the previous point's grey 100 (grey levels "
            "strictly increasing)");
  EXPECT_EQ(error_of({{nan, 1000, 0.3}}), "scene.toml: material.image.transfer[0]: grey = nan must be finite");
  EXPECT_EQ(error_of({{-inf, 1000, 0.3}}), "scene.toml: material.image.transfer[0]: grey = -inf must be finite");
  // The default context.
  try {
    TransferFunction t({{0, 0, 0.3}});
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "transfer function[0]: E = 0 must be > 0");
  }
  // Limits that are allowed.
  EXPECT_NO_THROW(TransferFunction({{0, 1e-9, -0.999}, {1, 1e12, 0.4999}}));
}

TEST(Transfer, PiecewiseLinearAndClamped) {
  const TransferFunction t({{0, 1000, 0.3}, {100, 3000, 0.45}, {200, 5000, 0.4}});
  ASSERT_EQ(t.points().size(), 3u);
  double e = 0, nu = 0;
  t.evaluate(50, &e, &nu);
  EXPECT_DOUBLE_EQ(e, 2000);
  EXPECT_DOUBLE_EQ(nu, 0.375);
  t.evaluate(150, &e, &nu);
  EXPECT_DOUBLE_EQ(e, 4000);
  EXPECT_DOUBLE_EQ(nu, 0.425);
  t.evaluate(175, &e, &nu);
  EXPECT_DOUBLE_EQ(e, 4500);
  EXPECT_DOUBLE_EQ(nu, 0.4125);
  // At the knots: the knot values.
  const double knots[][3] = {{0, 1000, 0.3}, {100, 3000, 0.45}, {200, 5000, 0.4}};
  for (const auto& k : knots) {
    t.evaluate(k[0], &e, &nu);
    EXPECT_DOUBLE_EQ(e, k[1]);
    EXPECT_DOUBLE_EQ(nu, k[2]);
  }
  // Clamped outside the table.
  for (double g : {-1.0, -1e300, -std::numeric_limits<double>::infinity()}) {
    t.evaluate(g, &e, &nu);
    EXPECT_EQ(e, 1000);
    EXPECT_EQ(nu, 0.3);
  }
  for (double g : {200.5, 1e300, std::numeric_limits<double>::infinity()}) {
    t.evaluate(g, &e, &nu);
    EXPECT_EQ(e, 5000);
    EXPECT_EQ(nu, 0.4);
  }
  // Either output may be skipped.
  e = -1;
  t.evaluate(50, &e, nullptr);
  EXPECT_DOUBLE_EQ(e, 2000);
  nu = -1;
  t.evaluate(50, nullptr, &nu);
  EXPECT_DOUBLE_EQ(nu, 0.375);
}

TEST(Transfer, DenseSweepStaysWithinNeighbouringKnots) {
  const TransferFunction t({{-50, 500, 0.1}, {0, 800, 0.49}, {0.5, 20000, 0.2}, {255, 21000, 0.3}});
  double prev_e = 0;
  for (double g = -100; g <= 300; g += 0.01) {
    double e, nu;
    t.evaluate(g, &e, &nu);
    EXPECT_GE(e, prev_e);  // E increases with grey in this table
    EXPECT_GT(nu, 0.1 - 1e-12);
    EXPECT_LT(nu, 0.49 + 1e-12);
    prev_e = e;
  }
}

TEST(Transfer, SinglePointIsConstant) {
  const TransferFunction t({{42, 3000, 0.45}});
  for (double g : {-1e9, 0.0, 42.0, 1e9}) {
    double e, nu;
    t.evaluate(g, &e, &nu);
    EXPECT_EQ(e, 3000);
    EXPECT_EQ(nu, 0.45);
  }
}

TEST(Transfer, MisuseThrows) {
  double e, nu;
  EXPECT_THROW(TransferFunction().evaluate(1, &e, &nu), std::logic_error);
  const TransferFunction t({{0, 1000, 0.3}});
  EXPECT_THROW(t.evaluate(std::nan(""), &e, &nu), std::invalid_argument);
}

}  // namespace
