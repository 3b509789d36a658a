// test_env_wall.cpp — Wall environment: numpy RandomState reproduction, hand-computed wall hits, the
// no-crossing property over long random rollouts, the geodesic distance around the wall, rendering, success rule,
// state round trip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <queue>
#include <random>
#include <vector>

#include "base/check.h"
#include "eval/envs/env.h"
#include "eval/envs/mt19937_numpy.h"
#include "eval/envs/policy.h"
#include "eval/envs/wall_sim.h"

namespace jwm {
namespace {

// --- MT19937 / numpy RandomState -------------------------------------------------------------------

TEST(NumpyRandomState, Mt19937StreamMatchesStdMt19937) {
  // libstdc++'s std::mt19937(seed) is an independent implementation of the same init_genrand + tempering.
  for (uint32_t seed : {5489u, 0u, 1u, 12345u, 4294967295u}) {
    NumpyRandomState rs(seed);
    std::mt19937 ref(seed);
    for (int i = 0; i < 2000; ++i) ASSERT_EQ(rs.next_u32(), ref()) << "seed " << seed << " draw " << i;
  }
  NumpyRandomState d(5489);
  EXPECT_EQ(d.next_u32(), 3499211612u);  // first output of the default-seeded MT19937
  NumpyRandomState d2(5489);
  uint32_t v = 0;
  for (int i = 0; i < 10000; ++i) v = d2.next_u32();
  EXPECT_EQ(v, 4123659995u);  // the C++ standard's required 10000th output of std::mt19937
}

TEST(NumpyRandomState, RandomSampleIsThe53BitFormula) {
  std::mt19937 ref(42);
  NumpyRandomState rs(42);
  for (int i = 0; i < 100; ++i) {
    const uint32_t a = ref() >> 5, b = ref() >> 6;
    const double expect = (static_cast<double>(a) * 67108864.0 + b) / 9007199254740992.0;
    ASSERT_EQ(rs.random_sample(), expect);
  }
}

TEST(NumpyRandomState, MatchesNumpyFixture) {
  // Expected values printed by /usr/bin/python3 with numpy 1.24.2:
  //   np.random.RandomState(7).random_sample(3), np.random.RandomState(7).standard_normal(3)
  NumpyRandomState rs(7);
  EXPECT_EQ(rs.random_sample(), 0.076308289373957172);
  EXPECT_EQ(rs.random_sample(), 0.77991879224011462);
  EXPECT_EQ(rs.random_sample(), 0.4384092314408935);
  NumpyRandomState g(7);
  EXPECT_NEAR(g.standard_normal(), 1.690525703800356, 1e-15);
  EXPECT_NEAR(g.standard_normal(), -0.46593737054083278, 1e-15);
  EXPECT_NEAR(g.standard_normal(), 0.032820163678584403, 1e-15);
  // np.random.RandomState(7).vonmises(0, 5, 3) (libm cos/acos/log may differ in the last bits)
  NumpyRandomState v(7);
  EXPECT_NEAR(v.vonmises(5), -0.053783363956271035, 1e-13);
  EXPECT_NEAR(v.vonmises(5), -0.49393305943551269, 1e-13);
  EXPECT_NEAR(v.vonmises(5), 0.19969009574331054, 1e-13);
}

// --- sampler ---------------------------------------------------------------------------------------

TEST(WallSampler, ReproducesReferenceGenerateRandomState) {
  // Fixture: DINO-WM DotWall.generate_random_state(seed) re-typed in Python with the DEFAULT_CFG numbers
  // (padding = 1.7*2, border_padding = 5-1+padding, …) and run with numpy 1.24.2 RandomState(seed).
  struct Row {
    uint32_t seed;
    double sx, sy, gx, gy;
  };
  const Row rows[] = {
      {0, 51.416446467978034, 37.05595810272488, 17.388405771477313, 34.208252603447328},
      {1, 51.50990578064728, 7.4056272410133683, 14.989800485586848, 22.27476257348652},
      {2, 38.87185741926762, 34.443393911632491, 15.33510721898447, 28.817861716819223},
      {100, 43.466322808707091, 28.286265464857351, 17.289969940595572, 48.962985710139264},
      {199, 56.273114982805083, 27.075311146868316, 19.317208842341458, 48.932308010271754},
      {4851, 42.852698644517552, 16.45865715976673, 19.285630347313692, 33.46858190492425},
      {4294967295u, 55.005367784507719, 46.22053685110069, 9.1769029276910512, 45.776177027182612},
  };
  for (const Row& r : rows) {
    const WallInitGoal ig = wall_sample_init_goal(r.seed);
    EXPECT_EQ(ig.start.x, r.sx) << r.seed;
    EXPECT_EQ(ig.start.y, r.sy) << r.seed;
    EXPECT_EQ(ig.goal.x, r.gx) << r.seed;
    EXPECT_EQ(ig.goal.y, r.gy) << r.seed;
  }
  auto env = env_make("wall");
  const EpisodeInit e = env->sample_init_goal(100);
  EXPECT_EQ(e.init_state, (std::vector<double>{43.466322808707091, 28.286265464857351}));
  EXPECT_EQ(e.goal_state, (std::vector<double>{17.289969940595572, 48.962985710139264}));
  env->reset(100);
  EXPECT_EQ(env->state(), e.init_state);
  EXPECT_THROW(env->reset(1ull << 32), std::exception);
}

TEST(WallSampler, OppositeRoomsWithinPaddedBounds) {
  int swapped = 0;
  for (uint32_t seed = 0; seed < 2000; ++seed) {
    const WallInitGoal ig = wall_sample_init_goal(seed);
    const bool start_left = ig.start.x < kWallX;
    EXPECT_NE(start_left, ig.goal.x < kWallX) << seed;
    swapped += !start_left;
    for (WallPos p : {ig.start, ig.goal}) {
      EXPECT_GE(p.y, 7.4 - 1e-12);
      EXPECT_LE(p.y, 56.6 + 1e-12);
      const bool left = p.x < kWallX;
      EXPECT_GE(p.x, left ? 7.4 - 1e-12 : 38.4 - 1e-12);
      EXPECT_LE(p.x, left ? 25.6 + 1e-12 : 56.6 + 1e-12);
    }
  }
  EXPECT_NEAR(swapped / 2000.0, 0.5, 0.05);  // the coin
}

// --- dynamics --------------------------------------------------------------------------------------

void expect_pos(WallPos got, double x, double y) {
  EXPECT_NEAR(got.x, x, 1e-12);
  EXPECT_NEAR(got.y, y, 1e-12);
}

TEST(WallStep, HandComputedCases) {
  expect_pos(wall_step({10, 10}, 1, 0.5), 12, 11);            // free: p + 2a, no clipping
  expect_pos(wall_step({10, 10}, 3, 4), 16, 18);              // |a| > 1 is not clipped
  expect_pos(wall_step({27, 20}, 1, 0), 28.5, 20.5);          // touches left face x=29 → (29,20)+(-0.5,+0.5)
  expect_pos(wall_step({27, 30}, 2, 0), 31, 30);              // through the door
  expect_pos(wall_step({30, 32}, 0.5, 1.5), 92.0 / 3 + 0.5, 33.5);  // door-frame edge y=34 at x=30.667
  expect_pos(wall_step({31, 28}, 0.5, -1.5), 31 + 2.0 / 3 + 0.5, 26.5);  // door-frame edge y=26 moving up-image
  expect_pos(wall_step({6, 30}, -2, 0), 4.5, 30.5);           // left border x=4
  expect_pos(wall_step({37, 20}, -2, 0), 35.5, 20.5);         // right room, wall face x=35
  // Corner: vertical hit (4, 4.5) at 2.5 from p1 beats horizontal hit (3.33, 4) at 3.33.
  expect_pos(wall_step({6, 6}, -2, -1.5), 4.5, 5.0);
  // Horizontal hit (28.933, 60) is closer than the vertical one (29, 61); after +0.5 the x clamps to 29
  // and the on-bound rule moves it 0.3 inside — in float32, as the reference (see the next test).
  expect_pos(wall_step({28.8, 58}, 0.1, 1.5), 28.700000762939453, 59.5);
}

TEST(WallStep, MiddleWallInsetIsFloat32AsInTheReference) {
  // The reference computes the inset off the middle wall as int64 tensor ± Python float, which PyTorch
  // evaluates in float32: the exact float32 values 28.700000762939453 and 35.29999923706055 (not 28.7 and
  // 35.3). Off the borders (Python ints) it stays double: 4.3 and 59.7 exactly. Compared exactly.
  EXPECT_EQ(wall_step({28.8, 58}, 0.1, 1.5).x, 28.700000762939453);  // clamped to the left room's face 29
  EXPECT_EQ(wall_step({29, 40}, 1, 0).x, 28.700000762939453);        // on the face: no ±0.5 push, inset
  EXPECT_EQ(wall_step({35, 40}, -1, 0).x, 35.29999923706055);        // right room, face 35
  EXPECT_NE(wall_step({35, 40}, -1, 0).x, 35.3);
  EXPECT_EQ(wall_step({4, 40}, -1, 0).x, 4.3);                        // left border: double
  EXPECT_EQ(wall_step({60, 40}, 1, 0).x, 59.7);                       // right border: double
  EXPECT_EQ(wall_step({10, 60}, 0.5, 1).y, 59.7);                     // bottom border: double
  EXPECT_EQ(wall_step({10, 4}, 0.5, -1).y, 4.3);                      // top border: double
}

TEST(WallStep, MatchesTorchTranscriptionOfCheckWallIntersect) {
  // Fixture: environments.md §1.3 transcribed op by op in PyTorch 1.13 (float64 tensors, torch.sign, torch.norm,
  // torch.clamp, as DINO-WM's DotWall.step), run by /usr/bin/python3 on random (p, a) near the walls, door and
  // borders: 30 steps that hit something, 10 free ones. Columns: px, py, ax, ay, expected x, expected y.
  // Re-created by tests/reference/wall_fixtures.py (ctest reference_wall_fixtures): the inputs are read from
  // these rows (their RNG was not recorded), the expected columns recomputed and compared exactly.
  const double rows[][6] = {
      {4.8889868400604497, 50.697197407482271, 0.27619230506984682, -1.5089327515702649, 5.4413714502001431, 47.679331904341744},
      {53.796119891339096, 55.565133897087264, -0.69006318099402542, -0.086881260891533516, 52.415993529351042, 55.391371375304196},
      {8.2194019608907212, 36.997454957899294, 0.075050463265290315, -0.60701612190133625, 8.3695028874213016, 35.783422714096623},
      {30.828327722707499, 30.844351206246028, 1.134306669006631, -2.5357481813191489, 33.495333074712356, 26.5},
      {13.12772561612298, 57.450920581143301, -1.0560891073991887, 1.5288306643701979, 11.866866764394619, 59.5},
      {9.4118580790895372, 44.013211373247955, 1.5288748792700337, -0.86455078954409115, 12.469607837629605, 42.284109794159775},
      {47.792617691168495, 58.211045862190737, 2.3798044687566726, 0.60195879550830789, 52.552226628681836, 59.414963453207349},
      {28.668684387606923, 29.71506556344081, 0.38180331123996836, 1.5959235532618337, 29.43229101008686, 32.906912669964477},
      {8.9617526570623838, 25.076860234172749, 0.090093224785080167, -0.14687164906510081, 9.1419391066325435, 24.783116936042546},
      {6.9524524360296809, 24.42872546555671, -4.3436489301541545, 1.6384569673138372, 4.5, 26.042412676991603},
      {8.2904922756520278, 25.048006828191056, -1.8121064368746482, 1.9024390894952576, 4.6662794019027309, 28.85288500718157},
      {37.21804920742597, 33.166634366198124, -0.6531081823357513, -1.1804670579444436, 35.911832842754471, 30.805700250309236},
      {39.545641698777082, 17.451547035173995, 1.5722212683693826, 2.0006067291637302, 42.690084235515847, 21.452760493501454},
      {35.082409874116642, 45.615561454571761, -1.8554845312925412, 1.8031822071421111, 35.5, 46.19564836243535},
      {43.394933044434374, 56.187490019286308, -0.23176027784893122, 2.6544409549406143, 43.562061307058777, 59.5},
      {4.9938497823768566, 31.388028453886204, -4.3736066276890684, -1.4577607538589139, 4.5, 31.556769762533406},
      {50.43854714269137, 55.658422991149159, -0.78631361323481042, 4.528041279520858, 50.184613842567408, 59.5},
      {59.021264577798391, 55.709513910963381, 2.7704976889019384, -0.39179114098209067, 59.5, 56.071105613667186},
      {50.774457227108705, 57.234992298935069, 1.5484787536806461, 1.7636472889871517, 53.702128397868293, 59.5},
      {27.406309430455288, 27.694390714768957, 2.9888171193298083, -1.7021837969497569, 30.8814428938391, 26.5},
      {27.950248218398229, 32.872028860372566, 0.53918498502822354, 2.0363746324056908, 28.5, 37.33669397111305},
      {4.7346538791937691, 56.109409609874, -0.48237703963827516, 0.2266955574794875, 4.5, 56.954663958677976},
      {36.233619245979632, 57.927889795562663, 3.339111221957713, 2.5132921043825749, 39.48658473881062, 59.5},
      {35.910431153033961, 55.805502019132597, -0.69066546873236123, 2.7434976611693234, 35.5, 59.921964477562341},
      {29.63383805501136, 33.853013941634657, 2.4288577268954752, 0.76963951260376096, 30.597702263852167, 33.5},
      {28.607594491610861, 6.4924308051925719, -0.13974250823966117, -1.4187059531205646, 28.862090106741473, 4.5},
      {32.336062341885309, 32.773754249665856, 1.2920364208256607, 1.3785121965678679, 33.98538417905079, 33.5},
      {28.881782189994176, 38.604882335945909, 0.43152558557766885, 2.9497119418730051, 28.5, 39.912965327014575},
      {38.781867507492791, 7.1488842370605976, -1.3613703252795073, -1.6890534972185522, 36.743879477430987, 4.5},
      {9.1324101126262924, 50.664650752004476, -2.7749956810061218, 1.032662879086252, 4.5, 53.074581437602674},
      {38.621168002132251, 57.611987456941335, -1.1855485337780922, 1.4409372049497806, 37.156401765726024, 59.5},
      {32.515972046858366, 28.66428876942544, -0.32827862175394745, -2.2078928457201923, 32.619834595316327, 26.5},
      {4.7446262536013002, 18.310089544123883, -1.1868616781288115, -1.3398826470354841, 4.5, 17.969459322327182},
      {31.483796992229863, 33.485762421766147, -1.613085165528042, 2.0574870613945508, 31.580630904544311, 33.5},
      {5.30311682330154, 27.811146953909677, -1.1582146557387196, 0.5128338194103943, 4.5, 28.888140496790925},
      {7.3401189469204784, 59.008983754467678, -1.2451434309194314, 1.5192184503846651, 7.0278872578262801, 59.5},
      {5.466112117809609, 25.345885127931659, -3.1090514522877863, -1.1237694770572542, 4.5, 25.315957568602961},
      {26.937671466390878, 34.33603115385413, 1.4843591937173346, 2.0087224451289289, 28.5, 37.626895812640591},
      {26.376948552745873, 15.483547341079257, 3.7281256761638071, 0.32556300504790742, 28.5, 16.212608425855251},
      {57.375374536640045, 55.14711107536079, 3.0302282441528821, 2.3981726947526978, 59.5, 57.724283028439892},
  };
  for (const auto& r : rows) {
    const WallPos q = wall_step({r[0], r[1]}, r[2], r[3]);
    EXPECT_EQ(q.x, r[4]) << r[0] << "," << r[1] << " + 2*(" << r[2] << "," << r[3] << ")";
    EXPECT_EQ(q.y, r[5]) << r[0] << "," << r[1] << " + 2*(" << r[2] << "," << r[3] << ")";
  }
}

TEST(WallStep, DegenerateSlopesStayFinite) {
  // Exactly vertical/horizontal motion: the reference divides by zero here; we take the limit.
  expect_pos(wall_step({30, 33}, 0, 1), 30.5, 33.5);   // straight down into the door frame
  expect_pos(wall_step({10, 5}, 0, -1), 10.5, 4.5);    // straight up into the top border
  expect_pos(wall_step({10, 30}, -4, 0), 4.5, 30.5);
}

TEST(WallStep, NeverCrossesTheWallExceptThroughTheDoor) {
  std::mt19937_64 gen(7);
  std::normal_distribution<double> n(0.0, 1.5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int64_t crossings = 0;
  WallPos p{15, 30};
  for (int64_t t = 0; t < 400000; ++t) {
    if (t % 2000 == 0) p = wall_sample_init_goal(static_cast<uint32_t>(t)).start;
    // Mostly random-walk steps, sometimes aimed at the door to get many crossings.
    double ax = n(gen), ay = n(gen);
    if (u(gen) < 0.3) {
      ax = (32 - p.x) / 4 + 0.3 * n(gen);
      ay = (30 - p.y) / 4 + 0.3 * n(gen);
    }
    const WallPos q = wall_step(p, ax, ay);
    ASSERT_TRUE(std::isfinite(q.x) && std::isfinite(q.y)) << t;
    ASSERT_FALSE(wall_in_solid(q.x, q.y)) << "step " << t << ": (" << p.x << "," << p.y << ") + 2(" << ax << ","
                                          << ay << ") -> (" << q.x << "," << q.y << ")";
    if ((p.x - kWallX) * (q.x - kWallX) < 0) {
      const double yc = p.y + (kWallX - p.x) * (q.y - p.y) / (q.x - p.x);
      ASSERT_GE(yc, kWallDoorLo) << t;
      ASSERT_LE(yc, kWallDoorHi) << t;
      ++crossings;
    }
    p = q;
  }
  EXPECT_GT(crossings, 100);  // the property was actually exercised
}

// --- geodesic distance ------------------------------------------------------------------------------

TEST(WallGeodesic, HandComputedPaths) {
  auto h = [](double x, double y) { return std::hypot(x, y); };
  // same room: straight
  EXPECT_DOUBLE_EQ(wall_geodesic({10, 10}, {20, 50}), h(10, 40));
  // straight through the door (y = 30 is inside [26, 34]); a door corner is touched, not blocked
  EXPECT_DOUBLE_EQ(wall_geodesic({10, 30}, {50, 30}), 40.0);
  EXPECT_DOUBLE_EQ(wall_geodesic({10, 26}, {50, 26}), 40.0);
  // both high up: around the upper block, over both upper door corners (29, 26) and (35, 26)
  EXPECT_NEAR(wall_geodesic({10, 10}, {50, 10}), h(19, 16) + 6 + h(15, 16), 1e-12);
  // the diagonal (10, 50) → (50, 10) would cross x = 35 at y = 25, inside the upper block: bent at (35, 26) only
  EXPECT_NEAR(wall_geodesic({10, 50}, {50, 10}), h(25, 24) + h(15, 16), 1e-12);
  // both low: around the lower block over (29, 34), (35, 34); symmetric in its arguments
  EXPECT_NEAR(wall_geodesic({50, 58}, {6, 40}), h(15, 24) + 6 + h(23, 6), 1e-12);
  EXPECT_DOUBLE_EQ(wall_geodesic({6, 40}, {50, 58}), wall_geodesic({50, 58}, {6, 40}));
  // inside the door and along a face
  EXPECT_DOUBLE_EQ(wall_geodesic({32, 30}, {32, 27}), 3.0);
  EXPECT_DOUBLE_EQ(wall_geodesic({29, 10}, {29, 50}), 40.0);  // x = 29 is the face, free (wall_in_solid is strict)
}

// An independent bound: the shortest 8-connected path over the free 1-px lattice (Dijkstra; a diagonal move between
// two free lattice points cannot cut a 6-px wall) is a feasible path, so it is never shorter than the exact
// geodesic, and it is at most the octile factor (1.0824) longer plus a lattice step at each end.
TEST(WallGeodesic, BoundedByTheLatticeShortestPath) {
  const int lo = 5, hi = 59, n = hi - lo + 1;
  auto id = [&](int x, int y) { return (y - lo) * n + (x - lo); };
  std::mt19937_64 gen(3);
  std::uniform_int_distribution<int> u(lo, hi);
  int cross = 0;
  for (int trial = 0; trial < 12; ++trial) {
    int sx, sy, gx, gy;
    do sx = u(gen), sy = u(gen); while (wall_in_solid(sx, sy));
    do gx = u(gen), gy = u(gen); while (wall_in_solid(gx, gy));
    std::vector<double> d(std::size_t(n) * n, INFINITY);
    using QE = std::pair<double, int>;
    std::priority_queue<QE, std::vector<QE>, std::greater<QE>> q;
    d[std::size_t(id(sx, sy))] = 0, q.push({0, id(sx, sy)});
    while (!q.empty()) {
      auto [dc, c] = q.top();
      q.pop();
      if (dc > d[std::size_t(c)]) continue;
      const int x = lo + c % n, y = lo + c / n;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int X = x + dx, Y = y + dy;
          if ((!dx && !dy) || X < lo || X > hi || Y < lo || Y > hi || wall_in_solid(X, Y)) continue;
          const double nd = dc + ((dx && dy) ? std::sqrt(2.0) : 1.0);
          if (nd < d[std::size_t(id(X, Y))]) d[std::size_t(id(X, Y))] = nd, q.push({nd, id(X, Y)});
        }
    }
    const double lat = d[std::size_t(id(gx, gy))], geo = wall_geodesic({double(sx), double(sy)}, {double(gx), double(gy)});
    ASSERT_TRUE(std::isfinite(lat));
    EXPECT_LE(geo, lat + 1e-9) << sx << "," << sy << " -> " << gx << "," << gy;
    EXPECT_LE(lat, 1.0824 * geo + 2.0) << sx << "," << sy << " -> " << gx << "," << gy;
    EXPECT_GE(geo, std::hypot(gx - sx, gy - sy) - 1e-9);
    cross += (sx < kWallX) != (gx < kWallX);
  }
  EXPECT_GE(cross, 3);  // pairs in opposite rooms were drawn
}

// --- rendering -------------------------------------------------------------------------------------

TEST(WallRender, LayoutAndDotCentroid) {
  std::vector<uint8_t> img(65 * 65 * 3);
  const WallPos p{15.3, 40.7};
  wall_render_native(img.data(), p);
  auto at = [&](int x, int y, int c) { return img[(y * 65 + x) * 3 + c]; };
  EXPECT_EQ(at(32, 10, 0), 0);   // wall body
  EXPECT_EQ(at(29, 50, 1), 0);   // wall face column
  EXPECT_EQ(at(32, 30, 0), 255); // door is free
  EXPECT_EQ(at(32, 30, 1), 255);
  EXPECT_EQ(at(4, 30, 0), 0);    // border lines at 4 and 60
  EXPECT_EQ(at(30, 60, 2), 0);
  EXPECT_EQ(at(50, 50, 1), 255); // background white
  // Brightest pixel is pure red at the nearest grid point; red weight = 255 - G.
  EXPECT_EQ(at(15, 41, 0), 255);
  EXPECT_EQ(at(15, 41, 1), 0);
  double sw = 0, sx = 0, sy = 0;
  for (int y = 0; y < 65; ++y)
    for (int x = 0; x < 65; ++x) {
      const double wgt = 255 - at(x, y, 1);
      if (at(x, y, 0) == 0) continue;
      sw += wgt;
      sx += wgt * x;
      sy += wgt * y;
    }
  EXPECT_NEAR(sx / sw, p.x, 0.05);
  EXPECT_NEAR(sy / sw, p.y, 0.05);

  // Upsampled 224 render keeps the dot at the half-pixel-mapped position.
  std::vector<uint8_t> big(224 * 224 * 3);
  wall_render(big.data(), p, 224, 224);
  sw = sx = sy = 0;
  for (int y = 0; y < 224; ++y)
    for (int x = 0; x < 224; ++x) {
      const uint8_t* px = &big[(y * 224 + x) * 3];
      if (px[0] < 250) continue;  // skip walls and their blurred edges
      const double wgt = 255 - px[1];
      sw += wgt;
      sx += wgt * x;
      sy += wgt * y;
    }
  const double s = 224.0 / 65;
  EXPECT_NEAR(sx / sw, (p.x + 0.5) * s - 0.5, 0.25);
  EXPECT_NEAR(sy / sw, (p.y + 0.5) * s - 0.5, 0.25);
}

// Checksums (byte sum, and Σ (i+1)·byte mod 2³²) of frames rendered by a PyTorch transcription of DINO-WM's
// DotWall._render_walls/_render_dot/channels_to_img (float64 dot position) and, for 224, of
// F.interpolate(bilinear, align_corners=False) + round() on that uint8 image — computed with torch 1.13
// (/usr/bin/python3). Exact equality means every pixel agrees with the reference formulas.
// Re-created by tests/reference/wall_fixtures.py (ctest reference_wall_fixtures), which reads the positions
// from MatchesTorchTranscriptionPixelForPixel, renders, checksums the HWC bytes and compares.
std::pair<uint64_t, uint64_t> image_checksum(const std::vector<uint8_t>& a) {
  uint64_t sum = 0, weighted = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sum += a[i];
    weighted = (weighted + (static_cast<uint64_t>(a[i]) * (i + 1)) % (1ull << 32)) % (1ull << 32);
  }
  return {sum, weighted};
}

TEST(WallRender, MatchesTorchTranscriptionPixelForPixel) {
  struct Row {
    double x, y;
    uint64_t s65, w65, s224, w224;
  };
  const Row rows[] = {
      {15.3, 40.7, 2737695, 137326502, 32467642, 3521163241u},
      {28.77, 26.2, 2739595, 172837278, 32490216, 4273686428u},
      {50.123456, 12.987654, 2737965, 187982909, 32470826, 2171162811u},
  };
  for (const Row& r : rows) {
    std::vector<uint8_t> a(65 * 65 * 3), b(224 * 224 * 3);
    wall_render(a.data(), {r.x, r.y}, 65, 65);
    wall_render(b.data(), {r.x, r.y}, 224, 224);
    EXPECT_EQ(image_checksum(a), std::make_pair(r.s65, r.w65)) << r.x << "," << r.y;
    EXPECT_EQ(image_checksum(b), std::make_pair(r.s224, r.w224)) << r.x << "," << r.y;
  }
}

TEST(WallRender, WindowedDotEqualsFullGridEvaluation) {
  // The renderer evaluates the Gaussian only near the dot; a full-grid evaluation written out here must give
  // the same bytes, for dots inside, on the edge of, and outside the 65×65 grid.
  std::mt19937_64 gen(5);
  std::uniform_real_distribution<double> u(-4, 69);
  std::vector<uint8_t> img(65 * 65 * 3);
  for (int k = 0; k < 300; ++k) {
    const WallPos p{k < 4 ? -0.5 + 65.0 * (k % 2) : u(gen), k < 4 ? 64.5 * (k / 2) : u(gen)};
    wall_render_native(img.data(), p);
    std::vector<double> g(65 * 65);
    double mx = 0;
    for (int y = 0; y < 65; ++y)
      for (int x = 0; x < 65; ++x) {
        const double n = std::sqrt((x - p.x) * (x - p.x) + (y - p.y) * (y - p.y));
        g[y * 65 + x] = std::exp(-(n * n) / (2 * 1.7 * 1.7)) / (2 * M_PI * 1.7 * 1.7);
        mx = std::max(mx, g[y * 65 + x]);
      }
    for (int y = 0; y < 65; ++y)
      for (int x = 0; x < 65; ++x) {
        const uint8_t* px = &img[(y * 65 + x) * 3];
        if (px[0] == 0) continue;  // wall
        const auto v = static_cast<uint8_t>(std::clamp(g[y * 65 + x] / mx * 255.0, 0.0, 255.0));
        ASSERT_EQ(px[1], 255 - v) << "dot (" << p.x << "," << p.y << ") pixel " << x << "," << y;
      }
  }
}

TEST(WallRender, DotHiddenBehindWall) {
  std::vector<uint8_t> img(65 * 65 * 3);
  wall_render_native(img.data(), {30, 15});  // dot centred inside the solid wall
  for (int y = 0; y < 65; ++y)
    for (int x = 26; x < 39; ++x) {
      const uint8_t* px = &img[(y * 65 + x) * 3];
      const bool wall = x >= 29 && x <= 35 && (y < 26 || y > 34);
      if (wall) {
        EXPECT_EQ(px[0] + px[1] + px[2], 0);
      }
    }
  EXPECT_LT(img[(15 * 65 + 28) * 3 + 1], 200);  // the dot's tail is visible just left of the wall
}

TEST(ImageResize, BilinearHalfPixelCentres) {
  // 1x2 → 1x4 upsampling: source coords (j+0.5)/2-0.5 = -0.25→0, 0.25, 0.75, 1.25→clamped.
  const uint8_t src[2] = {0, 100};
  uint8_t dst[4];
  image_resize_bilinear(dst, src, 1, 2, 1, 4, 1);
  EXPECT_EQ(dst[0], 0);
  EXPECT_EQ(dst[1], 25);
  EXPECT_EQ(dst[2], 75);
  EXPECT_EQ(dst[3], 100);
  const uint8_t src2[2] = {0, 2};  // 0.5 and 1.5 round half to even
  image_resize_bilinear(dst, src2, 1, 2, 1, 4, 1);
  EXPECT_EQ(dst[1], 0);
  EXPECT_EQ(dst[2], 2);
}

// --- Env interface ---------------------------------------------------------------------------------

TEST(WallEnv, StateRoundTripSuccessAndShapeChecks) {
  auto env = env_make("wall");
  EXPECT_EQ(env->spec().name, "wall");
  EXPECT_EQ(env->spec().render_size, 65);
  const double s[2] = {12.25, 44.125};
  env->set_state(s);
  EXPECT_EQ(env->state(), (std::vector<double>{12.25, 44.125}));
  EXPECT_EQ(env->proprio(), env->state());
  const double g_in[2] = {12.25 + 4.49, 44.125};
  const double g_out[2] = {12.25 + 3.2, 44.125 + 3.2};  // 4.525 away
  EXPECT_TRUE(env->success(g_in));
  EXPECT_FALSE(env->success(g_out));
  const double bad[3] = {1, 2, 3};
  EXPECT_THROW(env->step(bad), std::exception);
  EXPECT_THROW(env->set_state(bad), std::exception);
  const double nan_a[2] = {NAN, 0};
  EXPECT_THROW(env->step(nan_a), std::exception);
}

TEST(WallEnv, DeterministicBySeedAndDataPolicyStatistics) {
  DataPolicyOptions o;
  auto roll = [&](uint64_t seed) {
    auto env = env_make("wall");
    auto pol = data_policy_wall(o);
    env->reset(seed % 1000);
    pol->begin_episode(*env, seed);
    std::vector<double> xs;
    for (int t = 0; t < pol->episode_steps(); ++t) {
      const auto a = pol->act(*env);
      xs.insert(xs.end(), a.begin(), a.end());
      env->step(a);
      const auto st = env->state();
      xs.insert(xs.end(), st.begin(), st.end());
    }
    return xs;
  };
  EXPECT_EQ(roll(123456789), roll(123456789));
  EXPECT_NE(roll(1), roll(2));
  EXPECT_EQ(data_policy_wall(o)->episode_steps(), 50);

  // Action process: per-dim std ≈ sqrt(E[s²]/2) ≈ 0.75 (the released data's 0.752/0.747), lengths in [0.2, 1.8].
  auto env = env_make("wall");
  auto pol = data_policy_wall(o);
  double s1[2] = {0, 0}, s2[2] = {0, 0};
  int64_t n = 0;
  for (uint64_t ep = 0; ep < 400; ++ep) {
    pol->begin_episode(*env, ep * 7919 + 3);
    const auto st = env->state();
    ASSERT_FALSE(wall_in_solid(st[0], st[1]));
    for (int t = 0; t < 50; ++t) {
      const auto a = pol->act(*env);
      const double len = std::hypot(a[0], a[1]);
      ASSERT_GE(len, 0.2 - 1e-12);
      ASSERT_LE(len, 1.8 + 1e-12);
      for (int d = 0; d < 2; ++d) {
        s1[d] += a[d];
        s2[d] += a[d] * a[d];
      }
      ++n;
    }
  }
  for (int d = 0; d < 2; ++d) {
    const double mean = s1[d] / n, sd = std::sqrt(s2[d] / n - mean * mean);
    EXPECT_NEAR(sd, 0.75, 0.03) << d;
  }
}

// Actions are not clipped (as the reference) but refused beyond ±1e6 with a one-line error; before this
// check 1e308 overflowed the proposed position and wrote a NaN state. Actions in the thousands (what CMA-ES
// proposes on a flat cost) are simulated by the reference's rule, not refused.
TEST(WallEnv, RefusesHugeActionsAndStatesInsideWalls) {
  auto env = env_make("wall");
  const double start[2] = {16, 30};
  env->set_state(start);
  for (double big : {1e308, -1e20, 1e6 + 0.5}) {
    EXPECT_THROW(env->step(std::vector<double>{big, 0.5}), Error) << big;
    EXPECT_EQ(env->state(), (std::vector<double>{16, 30})) << "a refused action must not move the dot";
  }
  env->step(std::vector<double>{1e6, 0});  // the largest accepted action: through the door and out, finite
  for (double v : env->state()) EXPECT_TRUE(std::isfinite(v));
  std::vector<uint8_t> rgb(64 * 64 * 3);
  env->render(rgb.data(), 64, 64);  // a dot outside the arena renders (nothing of it), no overflow
  // (2833, 0.5) from (16, 30): the line crosses x = 29 at y* ≈ 30.0 inside the door, so no wall of the left room
  // is hit and p + 2a is accepted (the reference's door quirk, environments.md §1.3).
  env->set_state(start);
  env->step(std::vector<double>{2833, 0.5});
  EXPECT_EQ(env->state(), (std::vector<double>{16 + 2 * 2833.0, 31}));
  // (-1138, 0.2): crosses the left wall x = 4 at y* = c + 4k (k = 0.4 / -2276, c = 30 - 16k): hit, pushed back by
  // the noise (+0.5, +0.5) into the room.
  env->set_state(start);
  env->step(std::vector<double>{-1138, 0.2});
  const double k = 0.4 / -2276.0, ystar = (30 - 16 * k) + 4 * k;
  EXPECT_NEAR(env->state()[0], 4.5, 1e-9);
  EXPECT_NEAR(env->state()[1], ystar + 0.5, 1e-9);
  for (auto [x, y] : {std::pair{32.0, 10.0}, std::pair{1e300, 30.0}, std::pair{2.0, 30.0}, std::pair{30.0, 64.0}}) {
    const double s[2] = {x, y};
    EXPECT_THROW(env->set_state(s), Error) << x << "," << y;
  }
  const double door[2] = {32, 30};  // inside the wall's x-range but in the door: free
  EXPECT_NO_THROW(env->set_state(door));
}

}  // namespace
}  // namespace jwm
