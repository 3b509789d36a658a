// pusht.cpp — Push-T on Chipmunk 7 (the engine pymunk wraps): the reference's bodies, PD agent
// controller, 10 substeps per env step, OpenCV rendering, the scripted pushing expert and the Push-T
// data policy for `jwm gen-data --env pusht`. Facts come from environments.md §3; deviations are listed
// in docs/environments/pusht.md.
#include <chipmunk/chipmunk.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <opencv2/imgproc.hpp>

#include "base/check.h"
#include "base/rng.h"
#include "eval/envs/policy.h"
#include "eval/envs/pusht_env.h"
#include "eval/envs/registry.h"

namespace jwm {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDt = 0.01;   // physics step (100 Hz)
constexpr int kSubsteps = 10;  // 10 Hz control
constexpr double kKp = 100, kKv = 20;
constexpr double kAgentRadius = 15;
constexpr int kCanvas = 512;
constexpr double kPosMax = 512;      // positions accepted in [-512, 1024]: the arena plus one width each side
constexpr double kVelMax = 1e5;      // px/s, for set_state (a state a dataset or a caller hands in)
// Units of 100 px: a target 10^6 px away. The reference does not clip, and a planner may propose far targets
// (CMA-ES did, |a| = 11.3, on a trained Push-T model): those are simulated as the reference would (the agent
// leaves the arena, Chipmunk stays finite — tested up to 10^4); only what would make Chipmunk abort is refused.
constexpr double kActionMax = 1e4;
// Block polygons in body coordinates (add_tee with scale 30); the stem reuses the bar's moment (3000 total).
constexpr double kBar[4][2] = {{-60, 30}, {60, 30}, {60, 0}, {-60, 0}};
constexpr double kStem[4][2] = {{-15, 30}, {-15, 120}, {15, 120}, {15, 30}};
constexpr double kCogX = 0, kCogY = 45;  // unweighted mean of the two centroids, as the reference

int64_t rng_int(uint64_t& s, int64_t lo, int64_t hi) {  // [lo, hi)
  return lo + static_cast<int64_t>(rng_uniform(s) * static_cast<double>(hi - lo));
}

double wrap_angle(double a) {  // → (−π, π]
  a = std::fmod(a, 2 * kPi);
  if (a > kPi) a -= 2 * kPi;
  if (a <= -kPi) a += 2 * kPi;
  return a;
}
double mod_2pi(double a) {
  double r = std::fmod(a, 2 * kPi);
  if (r < 0) r += 2 * kPi;
  if (r >= 2 * kPi) r = 0;
  return r;
}

// The Debian Chipmunk build prints a 2-line debug banner on stdout at the first cpSpaceNew of the process;
// swallow it once so `--json` stdout stays clean.
void chipmunk_silence_banner() {
  static std::once_flag once;
  std::call_once(once, [] {
    std::fflush(stdout);
    const int saved = dup(1);
    const int devnull = open("/dev/null", O_WRONLY);
    if (saved >= 0 && devnull >= 0) dup2(devnull, 1);
    cpSpace* s = cpSpaceNew();
    cpSpaceFree(s);
    std::fflush(stdout);
    if (saved >= 0) {
      dup2(saved, 1);
      close(saved);
    }
    if (devnull >= 0) close(devnull);
  });
}

// One Chipmunk world. A fresh space on every set_state (as the reference's _setup): same hash ids, same
// shape iteration order, empty arbiter cache.
class PushTSim {
 public:
  PushTSim() { chipmunk_silence_banner(); }
  ~PushTSim() { destroy(); }
  PushTSim(const PushTSim&) = delete;
  PushTSim& operator=(const PushTSim&) = delete;

  void set(std::span<const double> s) {  // (7)
    JWM_CHECK(s.size() == 7, "pusht: state has {} values, expected 7", s.size());
    for (double v : s) JWM_CHECK(std::isfinite(v), "pusht: state contains a non-finite value");
    for (int i : {0, 1, 2, 3})
      JWM_CHECK(s[i] >= -kPosMax && s[i] <= kCanvas + kPosMax,
                "pusht: state position {} = {} out of range: expected [{}, {}] (the 512-px arena plus one width)", i, s[i],
                -kPosMax, kCanvas + kPosMax);
    for (int i : {5, 6})
      JWM_CHECK(std::abs(s[i]) <= kVelMax, "pusht: state velocity {} = {} out of range: expected |v| <= {} px/s", i, s[i],
                kVelMax);
    destroy();
    space_ = cpSpaceNew();
    cpSpaceSetGravity(space_, cpv(0, 0));
    cpSpaceSetDamping(space_, 0);
    cpBody* ground = cpSpaceGetStaticBody(space_);
    const double walls[4][4] = {{5, 506, 5, 5}, {5, 5, 506, 5}, {506, 5, 506, 506}, {5, 506, 506, 506}};
    for (const auto& w : walls) add_shape(cpSegmentShapeNew(ground, cpv(w[0], w[1]), cpv(w[2], w[3]), 2));
    agent_ = cpSpaceAddBody(space_, cpBodyNewKinematic());
    add_shape(cpCircleShapeNew(agent_, kAgentRadius, cpvzero));
    block_ = cpSpaceAddBody(space_, cpBodyNew(1, 3000));
    cpVect bar[4], stem[4];
    for (int i = 0; i < 4; ++i) {
      bar[i] = cpv(kBar[i][0], kBar[i][1]);
      stem[i] = cpv(kStem[i][0], kStem[i][1]);
    }
    add_shape(cpPolyShapeNew(block_, 4, bar, cpTransformIdentity, 0));
    add_shape(cpPolyShapeNew(block_, 4, stem, cpTransformIdentity, 0));
    cpBodySetCenterOfGravity(block_, cpv(kCogX, kCogY));
    cpBodySetVelocity(agent_, cpv(s[5], s[6]));
    cpBodySetPosition(agent_, cpv(s[0], s[1]));
    cpBodySetAngle(block_, s[4]);  // angle first so the origin lands where requested
    cpBodySetPosition(block_, cpv(s[2], s[3]));
    cpSpaceReindexShapesForBody(space_, block_);
    cpSpaceReindexShapesForBody(space_, agent_);
  }

  std::vector<double> get() const {
    const cpVect a = cpBodyGetPosition(agent_), b = cpBodyGetPosition(block_), v = cpBodyGetVelocity(agent_);
    return {a.x, a.y, b.x, b.y, mod_2pi(cpBodyGetAngle(block_)), v.x, v.y};
  }

  void step(double ax, double ay) {
    JWM_CHECK(std::isfinite(ax) && std::isfinite(ay), "pusht: action ({}, {}) is not finite", ax, ay);
    // The reference does not clip (its Box([0,0],[512,512]) is unused); a target more than kActionMax·100 px
    // away is refused instead: Chipmunk aborts on the velocities such a target produces (~1e308).
    JWM_CHECK(std::abs(ax) <= kActionMax && std::abs(ay) <= kActionMax,
              "pusht: action ({}, {}) out of range: expected |a| <= {} (a target within {} px; not clipped)", ax, ay,
              kActionMax, 100 * kActionMax);
    const cpVect p0 = cpBodyGetPosition(agent_);
    const cpVect target = cpv(p0.x + 100 * ax, p0.y + 100 * ay);
    for (int i = 0; i < kSubsteps; ++i) {
      const cpVect p = cpBodyGetPosition(agent_), v = cpBodyGetVelocity(agent_);
      const cpVect acc = cpv(kKp * (target.x - p.x) - kKv * v.x, kKp * (target.y - p.y) - kKv * v.y);
      cpBodySetVelocity(agent_, cpv(v.x + kDt * acc.x, v.y + kDt * acc.y));
      cpSpaceStep(space_, kDt);
    }
    const cpVect p1 = cpBodyGetPosition(agent_);
    JWM_CHECK(std::isfinite(p1.x) && std::isfinite(p1.y), "pusht: simulation diverged (agent position not finite)");
  }

  // Contact segments of the last step (every arbiter involves the block: the kinematic agent never touches
  // the static walls), for the red collision ticks of pymunk's debug draw.
  std::vector<std::array<double, 4>> contacts() const {
    std::vector<std::array<double, 4>> out;
    cpBodyEachArbiter(
        block_,
        [](cpBody*, cpArbiter* arb, void* data) {
          auto* o = static_cast<std::vector<std::array<double, 4>>*>(data);
          const cpContactPointSet set = cpArbiterGetContactPointSet(arb);
          for (int i = 0; i < set.count; ++i) {
            const cpVect p1 = set.points[i].pointA, p2 = set.points[i].pointB, n = set.normal;
            o->push_back({p1.x - 2 * n.x, p1.y - 2 * n.y, p2.x + 2 * n.x, p2.y + 2 * n.y});
          }
        },
        &out);
    return out;
  }

  cpBody* block() const { return block_; }

 private:
  void add_shape(cpShape* sh) { shapes_.push_back(cpSpaceAddShape(space_, sh)); }
  void destroy() {
    if (!space_) return;
    for (cpShape* sh : shapes_) {
      cpSpaceRemoveShape(space_, sh);
      cpShapeFree(sh);
    }
    shapes_.clear();
    cpSpaceRemoveBody(space_, agent_);
    cpSpaceRemoveBody(space_, block_);
    cpBodyFree(agent_);
    cpBodyFree(block_);
    cpSpaceFree(space_);
    space_ = nullptr;
  }
  cpSpace* space_ = nullptr;
  cpBody* agent_ = nullptr;
  cpBody* block_ = nullptr;
  std::vector<cpShape*> shapes_;
};

// ---- rendering (pygame drawing emulated with OpenCV primitives on a 512×512 RGB canvas) ----
cv::Point to_px(double x, double y) { return {static_cast<int>(std::rint(x)), static_cast<int>(std::rint(y))}; }

void draw_fat_segment(cv::Mat& img, cv::Point a, cv::Point b, const cv::Scalar& c) {
  cv::line(img, a, b, c, 4, cv::LINE_8);
  cv::circle(img, a, 2, c, cv::FILLED, cv::LINE_8);
  cv::circle(img, b, 2, c, cv::FILLED, cv::LINE_8);
}

// pygame filled discs cover [x0−r, x0+r−1]: centre at x0−0.5, drawn with one fractional bit.
void draw_disc(cv::Mat& img, cv::Point c, int r, const cv::Scalar& col) {
  cv::circle(img, cv::Point(2 * c.x - 1, 2 * c.y - 1), 2 * r, col, cv::FILLED, cv::LINE_8, 1);
}

void render_canvas(cv::Mat& img, const PushTSim& sim, std::span<const double> s) {  // img (512, 512, 3) RGB
  const cv::Scalar white(255, 255, 255), light_green(144, 238, 144), slate(119, 136, 153), slate_fill(142, 163, 183),
      light_gray(211, 211, 211), royal(65, 105, 225), royal_light(78, 126, 255), tick(231, 76, 60);
  img.setTo(white);
  auto poly_world = [](const double (*v)[2], double px, double py, double ang) {
    std::vector<cv::Point> pts;
    const double c = std::cos(ang), sn = std::sin(ang);
    for (int i = 0; i < 4; ++i) pts.push_back(to_px(px + c * v[i][0] - sn * v[i][1], py + sn * v[i][0] + c * v[i][1]));
    return pts;
  };
  // Goal "visual anchor" T, always at the reference's fixed pose.
  for (const auto* v : {kBar, kStem}) {
    const auto pts = poly_world(v, kPushTGoalX, kPushTGoalY, kPushTGoalAngle);
    cv::fillPoly(img, std::vector<std::vector<cv::Point>>{pts}, light_green, cv::LINE_8);
  }
  // Shapes in Chipmunk's iteration order: bar, stem, agent, walls.
  for (const auto* v : {kBar, kStem}) {
    const auto pts = poly_world(v, s[2], s[3], s[4]);
    cv::fillPoly(img, std::vector<std::vector<cv::Point>>{pts}, slate_fill, cv::LINE_8);
    for (int i = 0; i < 4; ++i) draw_fat_segment(img, pts[i], pts[(i + 1) % 4], slate);
  }
  const cv::Point ag = to_px(s[0], s[1]);
  draw_disc(img, ag, 15, royal);
  draw_disc(img, ag, 11, royal_light);
  const double walls[4][4] = {{5, 506, 5, 5}, {5, 5, 506, 5}, {506, 5, 506, 506}, {5, 506, 506, 506}};
  for (const auto& w : walls) draw_fat_segment(img, to_px(w[0], w[1]), to_px(w[2], w[3]), light_gray);
  for (const auto& c : sim.contacts())
    cv::line(img, cv::Point(static_cast<int>(std::lround(c[0] * 16)), static_cast<int>(std::lround(c[1] * 16))),
             cv::Point(static_cast<int>(std::lround(c[2] * 16)), static_cast<int>(std::lround(c[3] * 16))), tick, 1,
             cv::LINE_AA, 4);
}

class PushTEnv final : public Env {
 public:
  PushTEnv() {
    spec_.name = "pusht";
    spec_.action_dim = 2;
    spec_.proprio_dim = 4;
    spec_.state_dim = 7;
    spec_.control_hz = 10;
    spec_.render_size = 224;
    spec_.max_episode_steps = 30;
    reset(0);
  }
  const EnvSpec& spec() const override { return spec_; }
  void reset(uint64_t seed) override { set_state(sample_init_goal(seed).init_state); }
  void set_state(std::span<const double> s) override {
    sim_.set(s);
    state_.assign(s.begin(), s.end());
    state_[4] = mod_2pi(state_[4]);
    // Chipmunk stores the block's centre of gravity, so the origin read back can differ from the one set
    // by an ulp; report the state exactly as given until the first step.
  }
  std::vector<double> state() const override { return state_; }
  std::vector<double> proprio() const override { return {state_[0], state_[1], state_[5], state_[6]}; }
  void step(std::span<const double> a) override {
    JWM_CHECK(a.size() == 2, "pusht: action has {} values, expected 2", a.size());
    sim_.step(a[0], a[1]);
    state_ = sim_.get();
  }
  void render(uint8_t* rgb, int h, int w) override {
    JWM_CHECK(h > 0 && w > 0, "pusht: render size {}x{} must be positive", h, w);
    canvas_.create(kCanvas, kCanvas, CV_8UC3);
    render_canvas(canvas_, sim_, state_);
    cv::Mat out(h, w, CV_8UC3, rgb);
    if (h == kCanvas && w == kCanvas)
      canvas_.copyTo(out);
    else
      cv::resize(canvas_, out, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  }
  bool success(std::span<const double> g) const override {
    JWM_CHECK(g.size() == 7, "pusht: goal state has {} values, expected 7", g.size());
    double d2 = 0;
    for (int i = 0; i < 4; ++i) d2 += (g[i] - state_[i]) * (g[i] - state_[i]);
    double da = std::fabs(g[4] - state_[4]);
    da = std::min(da, 2 * kPi - da);
    return std::sqrt(d2) < kPushTSuccessPos && da < kPushTSuccessAngle;
  }
  // Emulates the reference's `dset` goals without a dataset: a random_state start, a random-length prefix
  // of an expert episode (a dataset offset), then 30 more expert steps give the goal (reachable by
  // construction in 30 env steps = 6 WM steps of frameskip 5).
  EpisodeInit sample_init_goal(uint64_t seed) override {
    uint64_t r = seed ^ 0x5075736854ull;  // "PushT"
    std::vector<double> s = {static_cast<double>(rng_int(r, 50, 450)), static_cast<double>(rng_int(r, 50, 450)),
                             static_cast<double>(rng_int(r, 100, 400)), static_cast<double>(rng_int(r, 100, 400)),
                             mod_2pi(rng_normal(r) * 2 * kPi - kPi), 0, 0};
    PushTPose target{kPushTGoalX, kPushTGoalY, kPushTGoalAngle};
    if (rng_uniform(r) < 0.5) target = {150 + 212 * rng_uniform(r), 150 + 212 * rng_uniform(r), 2 * kPi * rng_uniform(r)};
    const double noise_levels[4] = {0, 5, 10, 20};
    PushTExpert expert(target, noise_levels[rng_int(r, 0, 4)], rng_splitmix64(r));
    const int warmup = static_cast<int>(rng_int(r, 0, 80));
    PushTSim sim;
    sim.set(s);
    for (int t = 0; t < warmup; ++t) {
      const auto a = expert.act(s);
      sim.step(a[0], a[1]);
      s = sim.get();
    }
    EpisodeInit e;
    e.init_state = s;
    sim.set(s);  // the episode starts from a fresh space, as set_state will
    for (int t = 0; t < 30; ++t) {
      const auto a = expert.act(s);
      sim.step(a[0], a[1]);
      s = sim.get();
    }
    e.goal_state = s;
    return e;
  }

 private:
  EnvSpec spec_;
  PushTSim sim_;
  std::vector<double> state_;  // (7) as last set or stepped
  cv::Mat canvas_;  // (512, 512, 3) RGB drawing canvas, resized to the requested size
};

// ---- expert ----
struct Prim {
  double px, py;  // contact point on the face, body frame
  double nx, ny;  // outward face normal (the push goes along −n)
  double tx, ty;  // face tangent along which the corrective offset moves
  double lo, hi;  // allowed offset along the tangent
  int kind;       // 0..3 translation (+y, −y, +x, −x in body frame), 4.. rotation
};
// Translations push through the centre of gravity (0, 45); the ±x pushes sit at y = 50 to keep the
// agent clear of the bar's underside. Rotations push near the bar ends or the stem tip.
constexpr Prim kPrims[] = {
    {0, 0, 0, -1, 1, 0, -40, 40, 0},    {0, 120, 0, 1, 1, 0, -8, 8, 1},     {-15, 50, -1, 0, 0, 1, 0, 55, 2},
    {15, 50, 1, 0, 0, 1, 0, 55, 3},     {45, 0, 0, -1, 1, 0, 0, 0, 4},      {-45, 0, 0, -1, 1, 0, 0, 0, 4},
    {40, 30, 0, 1, 1, 0, 0, 0, 4},      {-40, 30, 0, 1, 1, 0, 0, 0, 4},     {15, 105, 1, 0, 0, 1, 0, 0, 4},
    {-15, 105, -1, 0, 0, 1, 0, 0, 4},
};
constexpr int kNumPrims = sizeof(kPrims) / sizeof(kPrims[0]);

double box_dist(double x, double y, double x0, double x1, double y0, double y1) {
  const double dx = std::max({x0 - x, 0.0, x - x1}), dy = std::max({y0 - y, 0.0, y - y1});
  return std::hypot(dx, dy);
}
double block_dist_body(double x, double y) {  // distance from a body-frame point to the T
  return std::min(box_dist(x, y, -60, 60, 0, 30), box_dist(x, y, -15, 15, 30, 120));
}

}  // namespace

PushTPose pusht_block_pose(std::span<const double> s) { return {s[2], s[3], s[4]}; }

std::array<double, 2> pusht_block_error(std::span<const double> s, const PushTPose& t) {
  return {std::hypot(s[2] - t.x, s[3] - t.y), std::fabs(wrap_angle(s[4] - t.angle))};
}

PushTExpert::PushTExpert(const PushTPose& target, double noise_px, uint64_t seed)
    : target_(target), noise_px_(noise_px), rng_(seed) {}

void PushTExpert::set_target(const PushTPose& t) {
  target_ = t;
  prim_ = -1;
  pushing_ = rotating_ = false;
}

bool PushTExpert::reached(std::span<const double> s) const {
  const auto e = pusht_block_error(s, target_);
  return e[0] < 8 && e[1] < kPi / 36;
}

std::array<double, 2> PushTExpert::act(std::span<const double> s) {
  const double ax = s[0], ay = s[1], bx = s[2], by = s[3], th = s[4];
  const double c = std::cos(th), sn = std::sin(th);
  auto to_world = [&](double x, double y) { return std::array<double, 2>{bx + c * x - sn * y, by + sn * x + c * y}; };
  auto to_body = [&](double x, double y) {
    const double dx = x - bx, dy = y - by;
    return std::array<double, 2>{c * dx + sn * dy, -sn * dx + c * dy};
  };
  const double delta = wrap_angle(target_.angle - th);
  const auto cog = to_world(kCogX, kCogY);
  const double gc = std::cos(target_.angle), gs = std::sin(target_.angle);
  const double gx = target_.x + gc * kCogX - gs * kCogY, gy = target_.y + gs * kCogX + gc * kCogY;
  const auto eb = [&] {  // COG error in the body frame
    const double dx = gx - cog[0], dy = gy - cog[1];
    return std::array<double, 2>{c * dx + sn * dy, -sn * dx + c * dy};
  }();
  const auto ab = to_body(ax, ay);

  std::array<double, 2> tgt{ax, ay};  // world target for the agent centre
  if (reached(s)) {
    prim_ = -1;
    pushing_ = false;
  } else {
    // Mode: rotate while the angle is off (hysteresis 12° in, 3° out), else translate the COG.
    if (std::fabs(delta) > kPi / 15) rotating_ = true;
    if (std::fabs(delta) < kPi / 60) rotating_ = false;
    const double ecomp[4] = {eb[1], -eb[1], eb[0], -eb[0]};  // progress wanted along each translation
    auto prim_cost = [&](int k) {  // lower is better; the travel to the pre-push point is a tie-breaker
      const Prim& p = kPrims[k];
      const auto q = to_world(p.px + 40 * p.nx, p.py + 40 * p.ny);
      return std::hypot(q[0] - ax, q[1] - ay) / 400.0 + (k == prim_ ? -0.3 : 0.0);
    };
    int want = prim_;
    if (rotating_) {
      const bool keep = prim_ >= 4 && [&] {
        const Prim& p = kPrims[prim_];
        const double tau = (p.px - kCogX) * (-p.ny) - (p.py - kCogY) * (-p.nx);
        return tau * delta > 0;
      }();
      if (!keep) {
        double best = 1e30;
        const double en = std::hypot(eb[0], eb[1]) + 1e-9;
        for (int k = 4; k < kNumPrims; ++k) {
          const Prim& p = kPrims[k];
          const double tau = (p.px - kCogX) * (-p.ny) - (p.py - kCogY) * (-p.nx);
          if (tau * delta <= 0) continue;
          // Prefer the rotation push whose side effect moves the COG toward the goal.
          const double cost = prim_cost(k) - 0.5 * ((-p.nx) * eb[0] + (-p.ny) * eb[1]) / en;
          if (cost < best) best = cost, want = k;
        }
      }
    } else {
      const bool keep = prim_ >= 0 && prim_ < 4 && ecomp[prim_] > 3;
      if (!keep) {
        double best = 1e30;
        want = -1;
        for (int k = 0; k < 4; ++k) {
          if (ecomp[k] <= 3) continue;
          const double cost = -ecomp[k] / 40.0 + prim_cost(k);
          if (cost < best) best = cost, want = k;
        }
      }
    }
    if (want != prim_) pushing_ = false;
    prim_ = want;
    if (prim_ >= 0) {
      const Prim& p = kPrims[prim_];
      // Corrective offset along the face: pick the side whose torque reduces the angle error.
      double off = 0;
      if (p.kind < 4 && p.hi > p.lo) {
        const double tau_per_off = p.tx * (-p.ny) - p.ty * (-p.nx);  // d(torque)/d(offset)
        const double base_tau = (p.px - kCogX) * (-p.ny) - (p.py - kCogY) * (-p.nx);
        const double want_tau = 400.0 * delta;  // ≈ 20 px offset per 3° of error
        off = tau_per_off != 0 ? (want_tau - base_tau) / tau_per_off : 0;
        off = std::clamp(off, p.lo, p.hi);
      }
      const double cx = p.px + off * p.tx, cy = p.py + off * p.ty;  // contact, body frame
      const auto q = to_world(cx + 40 * p.nx, cy + 40 * p.ny);       // pre-push point
      const double dn = (ab[0] - cx) * p.nx + (ab[1] - cy) * p.ny;   // agent distance along n
      const double dl = (ab[0] - cx) * p.tx + (ab[1] - cy) * p.ty;   // lateral misalignment
      if (!pushing_ && std::hypot(q[0] - ax, q[1] - ay) < 8) pushing_ = true;
      if (pushing_ && (dn > 50 || dn < 5 || std::fabs(dl) > 12)) pushing_ = false;
      if (pushing_) {
        tgt = to_world(cx + (kAgentRadius - 20) * p.nx, cy + (kAgentRadius - 20) * p.ny);
      } else {
        // Approach: straight if the segment stays clear of the T, else out to an orbit and around it.
        bool clear = true;
        for (int i = 1; i <= 20 && clear; ++i) {
          const double u = i / 20.0;
          const auto pb = to_body(ax + u * (q[0] - ax), ay + u * (q[1] - ay));
          if (block_dist_body(pb[0], pb[1]) < kAgentRadius + 4) clear = false;
        }
        if (clear) {
          tgt = q;
        } else {
          constexpr double kOrbit = 110;
          const double rx = ax - cog[0], ry = ay - cog[1], r = std::hypot(rx, ry);
          if (r < kOrbit - 10) {
            // Step away from the nearest point of the T (numerical gradient of the distance).
            const double d0 = block_dist_body(ab[0], ab[1]);
            const double gxb = block_dist_body(ab[0] + 1, ab[1]) - d0, gyb = block_dist_body(ab[0], ab[1] + 1) - d0;
            double ux = c * gxb - sn * gyb, uy = sn * gxb + c * gyb;
            const double un = std::hypot(ux, uy);
            if (un < 1e-9) ux = rx / (r + 1e-9), uy = ry / (r + 1e-9);
            else ux /= un, uy /= un;
            tgt = {ax + 40 * ux, ay + 40 * uy};
          } else {
            const double phi_a = std::atan2(ry, rx), phi_q = std::atan2(q[1] - cog[1], q[0] - cog[0]);
            const double dphi = std::clamp(wrap_angle(phi_q - phi_a), -0.5, 0.5);
            tgt = {cog[0] + kOrbit * std::cos(phi_a + dphi), cog[1] + kOrbit * std::sin(phi_a + dphi)};
          }
        }
      }
    }
  }
  double ox = tgt[0] - ax, oy = tgt[1] - ay;
  const double on = std::hypot(ox, oy);
  if (on > 45) ox *= 45 / on, oy *= 45 / on;  // bounded speed (≈ the reference data's action spread)
  if (noise_px_ > 0) ox += noise_px_ * rng_normal(rng_), oy += noise_px_ * rng_normal(rng_);
  return {ox / 100.0, oy / 100.0};
}

std::unique_ptr<Env> env_make_pusht() { return std::make_unique<PushTEnv>(); }

namespace {
// Expert episodes with one of several noise levels and a length in [100, 300]: pushes the T toward the
// reference's anchor pose or a random pose, and draws a new random pose whenever one is reached.
class PushTDataPolicy final : public DataPolicy {
 public:
  explicit PushTDataPolicy(const DataPolicyOptions& o) : o_(o), expert_({}, 0, 0) {}
  void begin_episode(Env& env, uint64_t episode_seed) override {
    rng_ = episode_seed ^ 0x7075736874646174ull;
    const double levels[4] = {0, 5, 10, 20};
    const double noise = o_.noise >= 0 ? o_.noise : levels[rng_int(rng_, 0, 4)];
    steps_ = o_.steps > 0 ? o_.steps : rng_int(rng_, 100, 301);
    expert_ = PushTExpert(draw_target(true), noise, rng_splitmix64(rng_));
  }
  std::vector<double> act(Env& env) override {
    const auto s = env.state();
    if (expert_.reached(s)) expert_.set_target(draw_target(false));
    const auto a = expert_.act(s);
    return {a[0], a[1]};
  }
  int64_t episode_steps() const override { return steps_; }

 private:
  PushTPose draw_target(bool first) {
    if (first && rng_uniform(rng_) < 0.5) return {kPushTGoalX, kPushTGoalY, kPushTGoalAngle};
    return {130 + 252 * rng_uniform(rng_), 130 + 252 * rng_uniform(rng_), 2 * kPi * rng_uniform(rng_)};
  }
  DataPolicyOptions o_;
  PushTExpert expert_;
  uint64_t rng_ = 0;
  int64_t steps_ = 200;
};
}  // namespace

std::unique_ptr<DataPolicy> data_policy_pusht(const DataPolicyOptions& o) { return std::make_unique<PushTDataPolicy>(o); }

// Push-T's row of the registry (registry.h): 18500 reference episodes (environments.md §3.6); one task, whose
// goals replay a dataset segment as the reference's `dset` goals do.
EnvInfo env_info_pusht() {
  // the reference's PushT stats are for rel_action/100; our env action is already in units of 100 px
  TaskInfo pusht{.name = "pusht",
                 .make = env_make_pusht,
                 .goal_source = GoalSource::dset,
                 .dist_dims = 4,  // agent xy + block xy, jointly (the success rule adds the block angle)
                 .success_dist = kPushTSuccessPos,
                 .budget = {.episodes = 96, .max_steps = 30, .act_steps = 6, .planner_iterations = 30},
                 .stats = {.action_mean = {-0.0087f, 0.0068f},
                           .action_std = {0.2019f, 0.2002f},
                           .proprio_mean = {236.6155f, 264.5674f, -2.93032f, 2.54308f},
                           .proprio_std = {101.1202f, 87.0112f, 74.84556f, 74.14009f}},
                 // state (7): agent x, y, block x, y, block angle in [0, 2π), agent vx, vy. The block angle is read
                 // as sin and cos: the raw angle wraps at 2π, which no smooth readout can follow.
                 .probe_targets = {{"agent_x", 0},
                                   {"agent_y", 1},
                                   {"block_x", 2},
                                   {"block_y", 3},
                                   {"block_angle_sin", 4, ProbeTransform::sin},
                                   {"block_angle_cos", 4, ProbeTransform::cos}}};
  return {.name = "pusht", .make = env_make_pusht, .data_policy = data_policy_pusht, .reference_episodes = 18500,
          .state_dim = 7, .tasks = {pusht}};
}

}  // namespace jwm
