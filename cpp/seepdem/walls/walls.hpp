// Walls: infinite planes and finite planar rectangles.
//
// A plane is one-sided: its unit normal points to the side where the balls are, and a ball
// whose centre lies at signed distance s < r (and s > -r) overlaps it by r - s.  A rectangle
// is two-sided (as a PFC facet): the contact normal runs from the closest point of the
// rectangle to the ball centre, so edges and corners are handled.
//
// A wall moves with the translational velocity set by the user or a controller (servo).
// After each force computation it holds the resultant force and moment (about `pos`) that
// the balls exert on it, and the sum of the normal stiffnesses of its contacts (used by
// stress servos to choose their gain).
#pragma once

#include <cmath>
#include <string>

#include "../common.hpp"

namespace seepdem {

enum class WallKind : int { Plane = 0, Rectangle = 1 };

struct Wall {
    WallKind kind = WallKind::Plane;
    Vec3 pos{0, 0, 0};      // a point of the plane / the rectangle centre [m]
    Vec3 normal{0, 0, 1};   // unit normal
    Vec3 u{1, 0, 0};        // rectangle in-plane unit axes (u, v, normal right-handed)
    Vec3 v{0, 1, 0};
    double half_u = 0.0;    // rectangle half-lengths along u and v [m]
    double half_v = 0.0;
    Vec3 vel{0, 0, 0};      // translational velocity [m/s]
    Vec3 force{0, 0, 0};    // resultant force of the balls on the wall [N]
    Vec3 moment{0, 0, 0};   // resultant moment about pos [N m]
    double kn_sum = 0.0;    // sum of the normal stiffness of its contacts [N/m]
    int contacts = 0;       // number of balls touching it
    Vec3 pos_at_build{0, 0, 0};  // position when the neighbour list was last built
};

// Geometry of the contact between a ball (centre x, radius r) and a wall.
// Returns true when they overlap; then n is the unit normal pointing from the wall to the
// ball and overlap > 0.  `reach` extends the test (used to collect near-contact candidates).
SEEPDEM_HD bool wall_contact(const Wall& w, Vec3 x, double r, double reach, Vec3& n, double& overlap) {
    Vec3 d = x - w.pos;
    if (w.kind == WallKind::Plane) {
        double s = dot(d, w.normal);
        if (s >= r + reach || s <= -r) return false;
        n = w.normal;
        overlap = r - s;
        return true;
    }
    double du = dot(d, w.u), dv = dot(d, w.v), dn = dot(d, w.normal);
    double cu = du < -w.half_u ? -w.half_u : (du > w.half_u ? w.half_u : du);
    double cv = dv < -w.half_v ? -w.half_v : (dv > w.half_v ? w.half_v : dv);
    Vec3 wv = (du - cu) * w.u + (dv - cv) * w.v + dn * w.normal;  // closest point -> centre
    double dist2 = norm2(wv);
    double rr = r + reach;
    if (dist2 >= rr * rr) return false;
    double dist = std::sqrt(dist2);
    if (dist > 1e-300) {
        n = (1.0 / dist) * wv;
    } else {
        n = w.normal;
    }
    overlap = r - dist;
    return true;
}

}  // namespace seepdem
