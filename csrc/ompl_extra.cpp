// C entry points to four of OMPL's own geometric planners that the ompl 2.0.1 Python bindings leave out
// (TRRT, BiTRRT, PDST, EST). setup.py builds it one of two ways (see csrc/README.md):
// * by default against Debian's OMPL 1.5.2 (libompl-dev), linked to Debian's libompl.so.16, which is copied
//   beside it; ttrobot/planning/ompl_extra.py loads it RTLD_LOCAL | RTLD_DEEPBIND, so this OMPL (its classes,
//   its seed generator, its log level) stays apart from the wheel's libompl.so 2.0.1 that the bindings use;
// * with OMPL_INCLUDE_DIR naming OMPL 2.0.1's headers, unlinked, its OMPL symbols resolved against the wheel's
//   already-loaded libompl.so (the planners that run are then the wheel's compiled ones).
// Only the extern "C" entry points are exported (-fvisibility=hidden): no C++ symbol of this library can
// interpose on either OMPL.
#include <ompl/base/MotionValidator.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/pdst/PDST.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/config.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <chrono>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;

#define TTR_API extern "C" __attribute__((visibility("default")))

extern "C" {
// 1 if the configuration q (dim doubles) is valid.
typedef int (*ttr_state_cb)(const double *q);
// The straight motion q0 -> q1: 1.0 if valid all along, else the fraction of it known valid (in [0, 1)).
typedef double (*ttr_motion_cb)(const double *q0, const double *q1);
}

namespace {

class CallbackMotionValidator : public ob::MotionValidator {
public:
    CallbackMotionValidator(const ob::SpaceInformationPtr &si, ttr_motion_cb cb, unsigned dim)
      : ob::MotionValidator(si), cb_(cb), dim_(dim) {}

    bool checkMotion(const ob::State *s1, const ob::State *s2) const override {
        return valid_fraction(s1, s2) >= 1.0;
    }

    bool checkMotion(const ob::State *s1, const ob::State *s2, std::pair<ob::State *, double> &lastValid) const override {
        double f = valid_fraction(s1, s2);
        if (f >= 1.0)
            return true;
        if (lastValid.first != nullptr)
            si_->getStateSpace()->interpolate(s1, s2, f, lastValid.first);
        lastValid.second = f;
        return false;
    }

private:
    double valid_fraction(const ob::State *s1, const ob::State *s2) const {
        const double *a = s1->as<ob::RealVectorStateSpace::StateType>()->values;
        const double *b = s2->as<ob::RealVectorStateSpace::StateType>()->values;
        double f = cb_(a, b);
        if (f >= 1.0)
            ++valid_;
        else
            ++invalid_;
        return f;
    }
    ttr_motion_cb cb_;
    unsigned dim_;
};

ob::PlannerPtr make_planner(const std::string &name, const ob::SpaceInformationPtr &si) {
    if (name == "TRRT") return std::make_shared<og::TRRT>(si);
    if (name == "BiTRRT") return std::make_shared<og::BiTRRT>(si);
    if (name == "PDST") return std::make_shared<og::PDST>(si);
    if (name == "EST") return std::make_shared<og::EST>(si);
    return nullptr;
}

void copy_status(const std::string &s, char *buf, int len) {
    if (buf == nullptr || len <= 0) return;
    std::strncpy(buf, s.c_str(), static_cast<size_t>(len - 1));
    buf[len - 1] = '\0';
}

}  // namespace

#define TTR_STR2(x) #x
#define TTR_STR(x) TTR_STR2(x)

// The planners this library offers, as a comma-separated list.
TTR_API const char *ttr_planners() { return "TRRT,BiTRRT,PDST,EST"; }

// OMPL's version these entry points were compiled against, from its version macros (Debian's config.h
// leaves OMPL_VERSION empty).
TTR_API const char *ttr_ompl_version() {
    return TTR_STR(OMPL_MAJOR_VERSION) "." TTR_STR(OMPL_MINOR_VERSION) "." TTR_STR(OMPL_PATCH_VERSION);
}

// Address of ompl::RNG::setSeed as this library resolved it: the Python side compares it with the
// address inside the OMPL library it meant this shim to use (a symbol-clash check).
TTR_API const void *ttr_rng_setseed_address() { return reinterpret_cast<const void *>(&ompl::RNG::setSeed); }

// Plan a path in a dim-D box [lo, hi] from start to goal with planner `name`, after seeding this OMPL's
// seed generator with `seed` (> 0) and setting its log level (quiet: none, else warnings).
// Returns the number of waypoints written to out_path (row-major, at most max_waypoints), 0 without
// an exact solution, -1 for an unknown planner, -2 for a path longer than max_waypoints, -3 for an
// exception (its message in status). status gets OMPL's word for how the solve ended; solve_s the
// wall time of solve() alone.
TTR_API int ttr_plan(const char *name, int dim, const double *lo, const double *hi, const double *start,
                     const double *goal, double time_limit_s, double range, unsigned seed, int quiet,
                     ttr_state_cb state_cb, ttr_motion_cb motion_cb, int max_waypoints, double *out_path,
                     double *solve_s, char *status, int status_len) {
    try {
        // reseeding after seeds were drawn is what we mean to do: silence OMPL's error about it
        ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
        ompl::RNG::setSeed(static_cast<std::uint_fast32_t>(seed));
        ompl::msg::setLogLevel(quiet ? ompl::msg::LOG_NONE : ompl::msg::LOG_WARN);
        auto space = std::make_shared<ob::RealVectorStateSpace>(static_cast<unsigned>(dim));
        ob::RealVectorBounds bounds(static_cast<unsigned>(dim));
        for (int i = 0; i < dim; ++i) {
            bounds.setLow(i, lo[i]);
            bounds.setHigh(i, hi[i]);
        }
        space->setBounds(bounds);
        auto si = std::make_shared<ob::SpaceInformation>(space);
        si->setStateValidityChecker([state_cb](const ob::State *s) {
            return state_cb(s->as<ob::RealVectorStateSpace::StateType>()->values) != 0;
        });
        si->setMotionValidator(std::make_shared<CallbackMotionValidator>(si, motion_cb, static_cast<unsigned>(dim)));
        si->setup();
        auto planner = make_planner(name, si);
        if (!planner) {
            copy_status(std::string("unknown planner ") + name, status, status_len);
            return -1;
        }
        auto pdef = std::make_shared<ob::ProblemDefinition>(si);
        ob::ScopedState<ob::RealVectorStateSpace> s0(space), s1(space);
        for (int i = 0; i < dim; ++i) {
            s0[i] = start[i];
            s1[i] = goal[i];
        }
        pdef->setStartAndGoalStates(s0, s1);
        auto objective = std::make_shared<ob::PathLengthOptimizationObjective>(si);
        objective->setCostThreshold(ob::Cost(std::numeric_limits<double>::infinity()));  // any path will do
        pdef->setOptimizationObjective(objective);
        if (range > 0.0 && planner->params().hasParam("range"))
            planner->params().setParam("range", std::to_string(range));
        // EST's goal bias: 0.05, its documented default and 2.0.1's; OMPL before 1.7 initialised it to 0.5 by
        // mistake (EST.h, fixed upstream in 2024), which makes 1.5.2's EST head for the goal ten times as often
        if (name == std::string("EST"))
            planner->params().setParam("goal_bias", "0.05");
        planner->setProblemDefinition(pdef);
        planner->setup();
        auto t0 = std::chrono::steady_clock::now();
        ob::PlannerStatus st = planner->solve(time_limit_s);
        auto t1 = std::chrono::steady_clock::now();
        *solve_s = std::chrono::duration<double>(t1 - t0).count();
        copy_status(st.asString(), status, status_len);
        if (st != ob::PlannerStatus::EXACT_SOLUTION || !pdef->hasExactSolution())
            return 0;
        auto path = pdef->getSolutionPath()->as<og::PathGeometric>();
        int n = static_cast<int>(path->getStateCount());
        if (n > max_waypoints)
            return -2;
        for (int k = 0; k < n; ++k) {
            const double *v = path->getState(k)->as<ob::RealVectorStateSpace::StateType>()->values;
            for (int i = 0; i < dim; ++i)
                out_path[k * dim + i] = v[i];
        }
        return n;
    } catch (const std::exception &e) {
        copy_status(e.what(), status, status_len);
        return -3;
    }
}
