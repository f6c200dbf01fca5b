// plain_contact_batch and bonded_contact_batch (contact/batch.hpp): ball_pair_geom +
// evaluate_contact<kKernelPlain or kKernelRolling> (+ parallel_bond_part), update path, per
// lane and branch-free.  Compiled with -fno-math-errno -fno-trapping-math
// -ffp-contract=off (CMakeLists.txt): the sqrt and the selects vectorise, no value changes.
#include "batch.hpp"

#include <cmath>

#include "../common.hpp"
#include "params.hpp"

namespace seepdem {

namespace {

// limit_vector, branch-free: (x, y, z) scaled to length `limit` when longer; returns whether it was.
inline bool limit_lane(double& x, double& y, double& z, double limit) {
    const double s2 = x * x + y * y + z * z;
    const bool slip = s2 > limit * limit;
    const double ls = limit / std::sqrt(s2 > 0.0 ? s2 : 1.0);
    x = slip ? ls * x : x;
    y = slip ? ls * y : y;
    z = slip ? ls * z : z;
    return slip;
}

// Roll: the model has rrlinear rolling resistance; Bond: a parallel bond on the lanes with
// hasb (each a loop of its own, so that all vectorise without conditional stores).  Mod: the
// stiffnesses come from the modulus (from_modulus); Dash: the dashpots there are (0: none, 1:
// the normal one, 2: any).  The loop is compiled once per case, as the compiler would not
// unswitch them: it computed both sides and selected one, two divisions and a square root a
// lane (of five and five) spent on a stiffness and a dashpot that the model does not have.
template <bool Roll, bool Bond, bool Mod, int Dash>
void batch_loop(ContactBatch& b, int n, const ContactParams& pm, double dt) {
    // the model's constants (linear_stiffness and the dashpots of evaluate_contact)
    const double pkn = pm.kn, pks = pm.ks, emod = pm.emod, kratio = pm.kratio;
    const double beta_n = pm.beta_n, beta_s = pm.beta_s;   // (viscous dashpots: Dash > 0, batch_for)
    const double fric = pm.fric;
    const bool notens = pm.no_tension != 0;
    const double rfric = pm.rfric;
    const double pbr = pm.pb_radmult, pbkn = pm.pb_kn, pbks = pm.pb_ks;
    const double pbten = pm.pb_ten, pbcoh = pm.pb_coh, pbtanfa = pm.pb_tanfa, pbmcf = pm.pb_mcf;
    for (int p = 0; p < n; ++p) {
        // --- geometry (ball_pair_geom) ---
        const double dist = std::sqrt(b.dx[p] * b.dx[p] + b.dy[p] * b.dy[p] + b.dz[p] * b.dz[p]);
        const double inv = 1.0 / dist;
        const double nx = inv * b.dx[p], ny = inv * b.dy[p], nz = inv * b.dz[p];
        const double ov = b.r1[p] + b.r2[p] - dist;
        const double cr1 = b.r1[p] - 0.5 * ov, cr2 = b.r2[p] - 0.5 * ov;
        const double ax = cr1 * b.w1x[p] + cr2 * b.w2x[p];
        const double ay = cr1 * b.w1y[p] + cr2 * b.w2y[p];
        const double az = cr1 * b.w1z[p] + cr2 * b.w2z[p];
        const double vrx = b.vx[p] - (ay * nz - az * ny);
        const double vry = b.vy[p] - (az * nx - ax * nz);
        const double vrz = b.vz[p] - (ax * ny - ay * nx);
        // --- normal spring and dashpots ---
        const double m1 = b.m1[p], m2 = b.m2[p];
        const double mc = m1 * m2 / (m1 + m2);
        const double vn = vrx * nx + vry * ny + vrz * nz;
        const double vtx = vrx - vn * nx, vty = vry - vn * ny, vtz = vrz - vn * nz;
        double kn = pkn, ks = pks;
        if constexpr (Mod) {
            const double r1 = b.r1[p], r2 = b.r2[p];
            const double rmin = r1 < r2 ? r1 : r2;
            kn = kPi * rmin * rmin * emod / (r1 + r2);
            ks = kn / kratio;
        }
        const double fn_el = kn * ov;
        const double cn = Dash >= 1 && beta_n > 0.0 ? 2.0 * beta_n * std::sqrt(mc * kn) : 0.0;
        const double cs = Dash >= 2 && beta_s > 0.0 ? 2.0 * beta_s * std::sqrt(mc * ks) : 0.0;
        double fn = fn_el - cn * vn;
        fn = (notens && fn < 0.0) ? 0.0 : fn;
        // --- shear spring: turned into the contact plane (magnitude kept), incremented, slip ---
        const double hx = b.hx[p], hy = b.hy[p], hz = b.hz[p];
        const double h2 = hx * hx + hy * hy + hz * hz;
        const double hn = hx * nx + hy * ny + hz * nz;
        const double qx = hx - hn * nx, qy = hy - hn * ny, qz = hz - hn * nz;
        const double q2 = qx * qx + qy * qy + qz * qz;
        const double sc = std::sqrt(h2 / (q2 > 0.0 ? q2 : 1.0));
        const bool keep = h2 == 0.0;          // a zero spring stays as it is
        const bool turn = !keep && q2 > 0.0;  // else it is the (zero) projection
        const double rx = keep ? hx : (turn ? sc * qx : qx);
        const double ry = keep ? hy : (turn ? sc * qy : qy);
        const double rz = keep ? hz : (turn ? sc * qz : qz);
        const double kdt = ks * dt;
        double sx = rx - kdt * vtx, sy = ry - kdt * vty, sz = rz - kdt * vtz;
        const bool slip = limit_lane(sx, sy, sz, fric * (fn_el > 0.0 ? fn_el : 0.0));
        b.hx[p] = sx;
        b.hy[p] = sy;
        b.hz[p] = sz;
        const bool dash = cs > 0.0 && !slip;
        const double fsx = dash ? sx - cs * vtx : sx;
        const double fsy = dash ? sy - cs * vty : sy;
        const double fsz = dash ? sz - cs * vtz : sz;
        // --- force on ball 1 and the moments of the shear force ---
        const double cx = ny * fsz - nz * fsy, cy = nz * fsx - nx * fsz, cz = nx * fsy - ny * fsx;
        double t1x = -cr1 * cx, t1y = -cr1 * cy, t1z = -cr1 * cz;
        double t2x = -cr2 * cx, t2y = -cr2 * cy, t2z = -cr2 * cz;
        if (Roll) {
            // rrlinear: Mr <- P (Mr - kr dt w_rel), kr = ks R^2, |Mr| <= mu_r R fn_el
            const double r1 = b.r1[p], r2 = b.r2[p];
            const double reff = r1 * r2 / (r1 + r2);
            const double rlimit = rfric * reff * (fn_el > 0.0 ? fn_el : 0.0);
            const double kr = ks * reff * reff;
            const double krdt = kr * dt;
            const double ux = b.mx[p] - krdt * (b.w1x[p] - b.w2x[p]);
            const double uy = b.my[p] - krdt * (b.w1y[p] - b.w2y[p]);
            const double uz = b.mz[p] - krdt * (b.w1z[p] - b.w2z[p]);
            const double un = ux * nx + uy * ny + uz * nz;
            double mx = ux - un * nx, my = uy - un * ny, mz = uz - un * nz;
            limit_lane(mx, my, mz, rlimit);
            b.mx[p] = mx;
            b.my[p] = my;
            b.mz[p] = mz;
            t1x = t1x + mx; t1y = t1y + my; t1z = t1z + mz;
            t2x = t2x - mx; t2y = t2y - my; t2z = t2z - mz;
        }
        if (!Bond) {
            b.fx[p] = fn * nx + fsx;
            b.fy[p] = fn * ny + fsy;
            b.fz[p] = fn * nz + fsz;
        } else {
            // --- the parallel bond (parallel_bond_part, update path, branch-free) ---
            const double r1 = b.r1[p], r2 = b.r2[p];
            const double rb = pbr * (r1 < r2 ? r1 : r2);
            const double rb2 = rb * rb;
            const double area = kPi * rb2;
            const double kna = pbkn * area, ksa = pbks * area;
            const double kn_dt = kna * dt, ks_dt = ksa * dt;
            const double sfn = b.bs[kPBFn][p] + kn_dt * vn;
            const double usx = b.bs[kPBFs][p] - ks_dt * vrx;
            const double usy = b.bs[kPBFs + 1][p] - ks_dt * vry;
            const double usz = b.bs[kPBFs + 2][p] - ks_dt * vrz;
            const double usn = usx * nx + usy * ny + usz * nz;
            const double sfx = usx - usn * nx, sfy = usy - usn * ny, sfz = usz - usn * nz;
            const double wrx = b.w1x[p] - b.w2x[p], wry = b.w1y[p] - b.w2y[p], wrz = b.w1z[p] - b.w2z[p];
            const double smt = b.bs[kPBMt][p] - (0.5 * rb2 * ks_dt) * (wrx * nx + wry * ny + wrz * nz);
            const double kb = 0.25 * rb2 * kn_dt;
            const double ubx = b.bs[kPBMb][p] - kb * wrx;
            const double uby = b.bs[kPBMb + 1][p] - kb * wry;
            const double ubz = b.bs[kPBMb + 2][p] - kb * wrz;
            const double ubn = ubx * nx + uby * ny + ubz * nz;
            const double smx = ubx - ubn * nx, smy = uby - ubn * ny, smz = ubz - ubn * nz;
            // the strengths, multiplied through by A rb, compared squared (parallel_bond_part)
            const double arb = area * rb;
            const double bend = 4.0 * pbmcf;
            const double twist = 2.0 * pbmcf * std::fabs(smt);
            const double rest1 = pbten * arb - sfn * rb;
            // (bitwise, not short-circuit operators: no control flow in the loop)
            const bool e1 = (rest1 < 0.0) | (bend * bend * (smx * smx + smy * smy + smz * smz) > rest1 * rest1);
            const double rest2 = (pbcoh * arb - sfn * rb * pbtanfa) - twist;
            const bool e2 = (rest2 < 0.0) | (rb2 * (sfx * sfx + sfy * sfy + sfz * sfz) > rest2 * rest2);
            const bool hb = b.hasb[p] != 0.0;
            const bool brk = e1 | e2;
            const double mode = e1 ? 1.0 : 2.0;
            b.broke[p] = (hb & brk) ? mode : 0.0;
            b.bs[kPBFn][p] = brk ? 0.0 : sfn;
            b.bs[kPBFs][p] = brk ? 0.0 : sfx;
            b.bs[kPBFs + 1][p] = brk ? 0.0 : sfy;
            b.bs[kPBFs + 2][p] = brk ? 0.0 : sfz;
            b.bs[kPBMt][p] = brk ? 0.0 : smt;
            b.bs[kPBMb][p] = brk ? 0.0 : smx;
            b.bs[kPBMb + 1][p] = brk ? 0.0 : smy;
            b.bs[kPBMb + 2][p] = brk ? 0.0 : smz;
            // the bond's parts (none when broken or absent) and the contact's (none in a gap)
            const bool live = hb & !brk;
            const double pfn = live ? -sfn : 0.0;
            const double pfx = live ? sfx : 0.0, pfy = live ? sfy : 0.0, pfz = live ? sfz : 0.0;
            const double pmx = live ? smt * nx + smx : 0.0;
            const double pmy = live ? smt * ny + smy : 0.0;
            const double pmz = live ? smt * nz + smz : 0.0;
            const bool tch = b.touch[p] != 0.0;
            const double cfn = tch ? fn : 0.0;
            const double cfx = tch ? fsx : 0.0, cfy = tch ? fsy : 0.0, cfz = tch ? fsz : 0.0;
            if (!Roll) {
                // as the force pass: one lever-arm product for both shear forces
                const double ftx = cfx + pfx, fty = cfy + pfy, ftz = cfz + pfz;
                const double fnt = cfn + pfn;
                b.fx[p] = fnt * nx + ftx;
                b.fy[p] = fnt * ny + fty;
                b.fz[p] = fnt * nz + ftz;
                const double qx = ny * ftz - nz * fty, qy = nz * ftx - nx * ftz, qz = nx * fty - ny * ftx;
                t1x = pmx - cr1 * qx; t1y = pmy - cr1 * qy; t1z = pmz - cr1 * qz;
                t2x = -(cr2 * qx) - pmx; t2y = -(cr2 * qy) - pmy; t2z = -(cr2 * qz) - pmz;
            } else {
                // the contact (with its rolling moment), then the bond added
                b.fx[p] = (cfn * nx + cfx) + (pfn * nx + pfx);
                b.fy[p] = (cfn * ny + cfy) + (pfn * ny + pfy);
                b.fz[p] = (cfn * nz + cfz) + (pfn * nz + pfz);
                const double qx = ny * pfz - nz * pfy, qy = nz * pfx - nx * pfz, qz = nx * pfy - ny * pfx;
                t1x = (tch ? t1x : 0.0) + (pmx - cr1 * qx);
                t1y = (tch ? t1y : 0.0) + (pmy - cr1 * qy);
                t1z = (tch ? t1z : 0.0) + (pmz - cr1 * qz);
                t2x = (tch ? t2x : 0.0) + (-(cr2 * qx) - pmx);
                t2y = (tch ? t2y : 0.0) + (-(cr2 * qy) - pmy);
                t2z = (tch ? t2z : 0.0) + (-(cr2 * qz) - pmz);
            }
        }
        b.t1x[p] = t1x;
        b.t1y[p] = t1y;
        b.t1z[p] = t1z;
        b.t2x[p] = t2x;
        b.t2y[p] = t2y;
        b.t2z[p] = t2z;
    }
}

}  // namespace

// the instance of batch_loop for the model's stiffness and dashpots (see there)
template <bool Roll, bool Bond>
void batch_for(ContactBatch& b, int n, const ContactParams& pm, double dt) {
    const bool visc = pm.damping == kDampViscous;
    const int dash = !visc ? 0 : (pm.beta_s > 0.0 ? 2 : (pm.beta_n > 0.0 ? 1 : 0));
    if (pm.from_modulus != 0) {
        if (dash == 0) batch_loop<Roll, Bond, true, 0>(b, n, pm, dt);
        else if (dash == 1) batch_loop<Roll, Bond, true, 1>(b, n, pm, dt);
        else batch_loop<Roll, Bond, true, 2>(b, n, pm, dt);
    } else {
        if (dash == 0) batch_loop<Roll, Bond, false, 0>(b, n, pm, dt);
        else if (dash == 1) batch_loop<Roll, Bond, false, 1>(b, n, pm, dt);
        else batch_loop<Roll, Bond, false, 2>(b, n, pm, dt);
    }
}

template <bool Rolling>
void plain_contact_batch(ContactBatch& b, int n, const ContactParams& pm, double dt) {
    if (Rolling && pm.rolling == kRollRRLinear) batch_for<true, false>(b, n, pm, dt);
    else batch_for<false, false>(b, n, pm, dt);
}

template <bool Rolling>
void bonded_contact_batch(ContactBatch& b, int n, const ContactParams& pm, double dt) {
    if (Rolling && pm.rolling == kRollRRLinear) batch_for<true, true>(b, n, pm, dt);
    else batch_for<false, true>(b, n, pm, dt);
}

template void plain_contact_batch<false>(ContactBatch&, int, const ContactParams&, double);
template void plain_contact_batch<true>(ContactBatch&, int, const ContactParams&, double);
template void bonded_contact_batch<false>(ContactBatch&, int, const ContactParams&, double);
template void bonded_contact_batch<true>(ContactBatch&, int, const ContactParams&, double);

}  // namespace seepdem
