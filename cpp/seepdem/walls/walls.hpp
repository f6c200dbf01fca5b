// Walls: infinite planes, finite planar rectangles and cylinders.
//
// A plane is one-sided: its unit normal points to the side where the balls are, and a ball
// whose centre lies at signed distance s < r (and s > -r) overlaps it by r - s.  A rectangle
// is two-sided (as a PFC facet): the contact normal runs from the closest point of the
// rectangle to the ball centre, so edges and corners are handled.
//
// A cylinder (the inrush sample's container) is touched from the inside: `pos` is a point of
// its axis, `normal` the unit axis, `radius` R.  A ball at distance rho from the axis has the
// signed distance s = R - rho to the wall (positive inside); like a plane it overlaps when
// -r < s < r, by r - s, and the contact normal points from the wall towards the axis.  The
// wall spans axial_min <= t <= axial_max, t = (x - pos) . axis (infinite by default); beyond
// an end only the rim circle can touch (as a rectangle's edge, normal from the rim to the
// centre).  A cylinder has no opening and no servo.
//
// A plane or rectangle may have an opening (circle or rectangle): a ball over it touches only
// the opening's rim, so balls smaller than the opening pass (an outlet region behind it then
// removes them: Engine::outlets).
//
// A wall moves with the translational velocity set by the user or by its stress servo.
// After each force computation it holds the resultant force and moment (about `pos`) that
// the balls exert on it, and the sum of the normal stiffnesses of its contacts (used by
// stress servos to choose their gain).
#pragma once

#include <cmath>
#include <string>

#include "../common.hpp"

namespace seepdem {

enum class WallKind : int { Plane = 0, Rectangle = 1, Cylinder = 2 };
enum class HoleKind : int { None = 0, Circle = 1, Rectangle = 2 };

struct Wall {
    WallKind kind = WallKind::Plane;
    Vec3 pos{0, 0, 0};      // a point of the plane / the rectangle centre [m]
    Vec3 normal{0, 0, 1};   // unit normal (cylinder: the unit axis)
    Vec3 u{1, 0, 0};        // rectangle in-plane unit axes (u, v, normal right-handed); for a
                            // cylinder u is a radial direction perpendicular to the axis (used
                            // for a ball centred on the axis)
    Vec3 v{0, 1, 0};
    double half_u = 0.0;    // rectangle half-lengths along u and v [m]
    double half_v = 0.0;
    double radius = 0.0;           // cylinder radius R [m]
    double axial_min = -HUGE_VAL;  // cylinder extent along the axis from pos [m]
    double axial_max = HUGE_VAL;
    Vec3 vel{0, 0, 0};      // translational velocity [m/s]
    Vec3 force{0, 0, 0};    // resultant force of the balls on the wall [N]
    Vec3 moment{0, 0, 0};   // resultant moment about pos [N m]
    double kn_sum = 0.0;    // sum of the normal stiffness of its contacts [N/m]
    double fn_elastic = 0.0; // elastic normal push of the balls along -normal [N] (servo input)
    int contacts = 0;       // number of balls touching it
    Vec3 pos_at_build{0, 0, 0};  // position when the neighbour list was last built
    // an opening: a circle of radius hole_a, or a rectangle of half-sides hole_a (along u)
    // and hole_b (along v), centred at pos + hole_u u + hole_v v; balls pass through it and
    // touch only its rim
    HoleKind hole = HoleKind::None;
    double hole_u = 0.0, hole_v = 0.0;
    double hole_a = 0.0, hole_b = 0.0;
    // a screen (sieve): balls of radius below `screen` pass through the wall everywhere, as
    // through a mesh of that opening; larger balls touch it as usual (0: a solid wall)
    double screen = 0.0;
    // stress servo (PFC "wall servo"): after every force evaluation inside a cycle the wall's
    // velocity along its normal becomes v = G (F_target - F_measured), G = alpha / (K_c dt),
    // capped at servo_vmax; F_measured = fn_elastic (the balls' elastic push), F_target =
    // servo_stress * servo_area.  With no contact (K_c = 0) it closes at servo_vmax.
    int servo = 0;
    double servo_stress = 0.0;   // [Pa]
    double servo_area = 0.0;     // [m^2]
    double servo_alpha = 0.8;    // [-]
    double servo_vmax = 0.0;     // [m/s]
};

// Servo velocity of a wall (see Wall::servo); dt the time step.  The measured force is the
// elastic part of the balls' push: a contact dashpot would feed the wall's own velocity back
// with a loop gain c alpha / (K_c dt) > 1 and make the servo chatter.  At rest both agree.
SEEPDEM_HD Vec3 servo_velocity(const Wall& w, double dt) {
    if (w.kind == WallKind::Cylinder) return {0.0, 0.0, 0.0};   // no servo on a cylinder
    const double f_meas = w.fn_elastic;
    const double f_target = w.servo_stress * w.servo_area;
    double v;
    if (w.kn_sum > 0.0) {
        v = w.servo_alpha / (w.kn_sum * dt) * (f_target - f_meas);
    } else {
        v = f_target > f_meas ? w.servo_vmax : -w.servo_vmax;
    }
    if (v > w.servo_vmax) v = w.servo_vmax;
    if (v < -w.servo_vmax) v = -w.servo_vmax;
    return v * w.normal;
}

// Geometry of the contact between a ball (centre x, radius r) and a wall.
// Returns true when they overlap; then n is the unit normal pointing from the wall to the
// ball and overlap > 0.  `reach` extends the test (used to collect near-contact candidates).
// Contact with a closest wall point at offset wv from the ball centre (wv: point -> centre).
SEEPDEM_HD bool contact_from_point(Vec3 wv, double r, double reach, Vec3 fallback, Vec3& n, double& overlap) {
    const double dist2 = norm2(wv);
    const double rr = r + reach;
    if (dist2 >= rr * rr) return false;
    const double dist = std::sqrt(dist2);
    n = dist > 1e-300 ? (1.0 / dist) * wv : fallback;
    overlap = r - dist;
    return true;
}

// Cylinder touched from the inside (see the top of this file).
SEEPDEM_HD bool cylinder_contact(const Wall& w, Vec3 x, double r, double reach, Vec3& n, double& overlap) {
    const Vec3 d = x - w.pos;
    const double t = dot(d, w.normal);
    const Vec3 radial = d - t * w.normal;
    const double rho = std::sqrt(norm2(radial));
    const Vec3 e = rho > 1e-300 ? (1.0 / rho) * radial : w.u;   // outward radial unit vector
    if (t >= w.axial_min && t <= w.axial_max) {
        const double s = w.radius - rho;
        if (s >= r + reach || s <= -r) return false;
        n = -e;
        overlap = r - s;
        return true;
    }
    const double te = t < w.axial_min ? w.axial_min : w.axial_max;
    const Vec3 rim = w.pos + te * w.normal + w.radius * e;
    return contact_from_point(x - rim, r, reach, -e, n, overlap);
}

// The lengths wall_contact's distance is computed from, for a ball centre x (the scale of its
// round-off: the offset from the wall's point, and a cylinder's radius) [m].
SEEPDEM_HD double wall_length_scale(const Wall& w, Vec3 x) {
    return std::sqrt(norm2(x - w.pos)) + (w.kind == WallKind::Cylinder ? w.radius : 0.0);
}

// The contact with an infinite plane at signed distance dn (along its normal) of the ball's centre.
// n and overlap are written whether or not it touches (a caller reads them only if it does), and
// the test has no branch: the force pass's wall gather takes the result as a number (a lane that
// counts or not, gather_walls), with nothing to mispredict.
SEEPDEM_INLINE bool plane_contact(const Wall& w, double dn, double r, double reach, Vec3& n, double& overlap) {
    n = w.normal;
    overlap = r - dn;
    return !(dn >= r + reach) & !(dn <= -r);
}

SEEPDEM_HD bool wall_contact_any(const Wall& w, Vec3 x, double r, double reach, Vec3& n, double& overlap) {
    if (r < w.screen) return false;   // passes the screen's mesh
    if (w.kind == WallKind::Cylinder) return cylinder_contact(w, x, r, reach, n, overlap);
    const Vec3 d = x - w.pos;
    const double dn = dot(d, w.normal);
    if (w.hole != HoleKind::None) {
        // in-plane offset from the hole centre; inside the opening only the rim can touch
        const double qu = dot(d, w.u) - w.hole_u, qv = dot(d, w.v) - w.hole_v;
        bool inside;
        double ru, rv;   // closest rim point, in-plane, relative to the hole centre
        if (w.hole == HoleKind::Circle) {
            const double rho = std::sqrt(qu * qu + qv * qv);
            inside = rho < w.hole_a;
            if (rho > 0.0) {
                ru = w.hole_a * qu / rho;
                rv = w.hole_a * qv / rho;
            } else {
                ru = w.hole_a;
                rv = 0.0;
            }
        } else {
            inside = qu > -w.hole_a && qu < w.hole_a && qv > -w.hole_b && qv < w.hole_b;
            const double eu = w.hole_a - (qu < 0.0 ? -qu : qu), ev = w.hole_b - (qv < 0.0 ? -qv : qv);
            if (eu < ev) {
                ru = qu < 0.0 ? -w.hole_a : w.hole_a;
                rv = qv;
            } else {
                ru = qu;
                rv = qv < 0.0 ? -w.hole_b : w.hole_b;
            }
        }
        if (inside) {
            const Vec3 rim = w.pos + (w.hole_u + ru) * w.u + (w.hole_v + rv) * w.v;
            return contact_from_point(x - rim, r, reach, w.normal, n, overlap);
        }
    }
    if (w.kind == WallKind::Plane) return plane_contact(w, dn, r, reach, n, overlap);
    const double du = dot(d, w.u), dv = dot(d, w.v);
    const double cu = du < -w.half_u ? -w.half_u : (du > w.half_u ? w.half_u : du);
    const double cv = dv < -w.half_v ? -w.half_v : (dv > w.half_v ? w.half_v : dv);
    return contact_from_point((du - cu) * w.u + (dv - cv) * w.v + dn * w.normal, r, reach, w.normal, n, overlap);
}

// The contact of a ball (centre x, radius r) with wall w within `reach`: the unit normal n from
// the wall to the ball and the overlap.  An infinite plane without a hole that the ball does
// not pass (box walls, most candidates) inline, through the plane_contact of
// wall_contact_any; any other wall through wall_contact_any.
SEEPDEM_INLINE bool wall_contact(const Wall& w, Vec3 x, double r, double reach, Vec3& n, double& overlap) {
    if (w.kind == WallKind::Plane && w.hole == HoleKind::None && !(r < w.screen))
        return plane_contact(w, dot(x - w.pos, w.normal), r, reach, n, overlap);
    return wall_contact_any(w, x, r, reach, n, overlap);
}

}  // namespace seepdem
