// landscape.h — the Wall energy landscape (`jwm landscape`, docs/planning.md "Pictures"): for one fixed goal, the
// planning cost over a lattice of agent positions — the learned model's after a one-step prediction with a zero
// action, the oracle's (the true frame at that position, encoded) — beside the true distance around the wall
// through the door; one CSV and one PNG with the panels side by side. The picture shows why CEM finds the door
// and a gradient planner does not: a cost that falls towards the goal straight through the wall has no slope that
// leads around it.
// defines: Landscape, landscape_lattice, landscape_costs, landscape_spearman, landscape_argmin, landscape_csv,
//          landscape_png, landscape_register_cli
#pragma once
#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

#include "data/norm_stats.h"
#include "eval/envs/wall_sim.h"
#include "eval/plan/objective.h"
#include "eval/plan/world_model.h"

namespace jwm {

// One lattice over the Wall arena and its panels. Cell (iy, ix) is the agent at (xs[ix], ys[iy]) (image column,
// row); the vectors over cells are (ny, nx) row-major, NaN on cells inside a wall.
struct Landscape {
  std::vector<double> xs, ys;          // (nx), (ny) the lattice coordinates
  WallPos goal;
  std::optional<WallPos> start;        // the episode's start when the goal came from an episode (marked)
  std::vector<uint8_t> free;           // (ny, nx) 1 = a free position (!wall_in_solid)
  std::vector<double> geodesic;        // (ny, nx) wall_geodesic to the goal
  std::vector<double> oracle;          // (ny, nx) oracle: cost of the true frame's embedding
  std::vector<double> model;           // (ny, nx) learned model: cost after one zero-action prediction (or empty)
  std::vector<double> model_embed;     // (ny, nx) learned model: cost of the observation's embedding itself (or empty)
  std::string objective, oracle_desc, model_desc;  // for titles and landscape.json
};

// The lattice x, y = 5, 5 + step, ... < 60 (the free range of the arena's borders at 4 and 60) with free cells and
// the geodesic distance to goal filled in; the cost panels empty. step in [0.25, 8]; goal a free position.
Landscape landscape_lattice(double step, WallPos goal);

// Costs over the free cells of L (NaN elsewhere), against the goal frame: the agent rendered at each position at
// render size R, encoded by wm; embed (ny, nx) = objective cost of that embedding, pred (ny, nx) (when non-null) =
// objective cost of wm's one-step prediction from it with the zero env action (normalized by stats: (0 − μ)/σ in
// each of the frameskip slots). Each cost is objective_cost (o: L2 or L1 on the visual tokens + α × the proprio
// embedding's) — the quantity a planner minimizes at the last step.
void landscape_costs(std::vector<double>* embed, std::vector<double>* pred, WorldModel& wm, const NormStats& stats,
                     const Landscape& L, const ObjectiveConfig& o, int R);

// Spearman's ρ of panel v against the geodesic distance over the free cells.
double landscape_spearman(const Landscape& L, const std::vector<double>& v);
// The free cell where panel v is smallest (its lattice position).
WallPos landscape_argmin(const Landscape& L, const std::vector<double>& v);

// The CSV: x,y,free,geodesic,oracle_cost,model_cost,model_embed_cost (one row per cell, y-major; "nan" inside
// walls and in the model columns without a model).
std::string landscape_csv(const Landscape& L);
// The PNG (encoded bytes): one heat map per panel side by side (geodesic, oracle, learned model when present),
// each with its colour bar and range; walls filled, the door's opening outlined and labelled, the goal a star,
// the start a circle.
std::string landscape_png(const Landscape& L);

void landscape_register_cli(CLI::App& app);

}  // namespace jwm
