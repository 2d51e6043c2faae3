// The double maths that GLSL lacks (it has no double sin, cos, tan, asin, acos, atan, sinh, cosh,
// tanh, exp, exp2, log, log2, pow, radians, degrees): the float64 rewrite of a user's map
// (sdfbench/scene/glsl.py) calls these in their place.  Built from what GLSL has in double
// (+, -, *, /, sqrt, floor, fma, frexp, ldexp); each is tested against numpy over its domain
// (tests/test_user_glsl.py, which prints the largest error in ulps).
//
// Constants: pi/2 in three parts of 33, 33 and 53 bits (k times each of the first two is exact
// for |k| < 2^20), ln 2 in two (32 bits and the rest), each the double nearest the true value's
// part (computed with mpmath at 60 digits).

const double sdfb_DINF = packDouble2x32(uvec2(0u, 0x7FF00000u));
const double sdfb_DNAN = packDouble2x32(uvec2(0u, 0x7FF80000u));
const double sdfb_PIO2_1 = 1.5707963267341256lf;
const double sdfb_PIO2_2 = 6.077100506303966e-11lf;
const double sdfb_PIO2_3 = 2.0222662487959506e-21lf;
const double sdfb_PI_HI = 3.141592653589793lf, sdfb_PI_LO = 1.2246467991473532e-16lf;
const double sdfb_PIO2_HI = 1.5707963267948966lf, sdfb_PIO2_LO = 6.123233995736766e-17lf;
const double sdfb_PIO6_HI = 0.5235987755982989lf, sdfb_PIO6_LO = -5.360408832255455e-17lf;
const double sdfb_LN2_HI = 0.6931471803691238lf, sdfb_LN2_LO = 1.9082149292705877e-10lf;
const double sdfb_INVLN2 = 1.4426950408889634lf, sdfb_TWO_OVER_PI = 0.6366197723675814lf;
const double sdfb_SQRT3 = 1.7320508075688772lf, sdfb_TAN_PI12 = 0.2679491924311227lf;
const double sdfb_SQRT_HALF = 0.7071067811865476lf;

// 2^k x for any int k a double's exponent can take (two steps: ldexp's argument stays in range)
double sdfb_scale2(const double x, const int k) { return ldexp(ldexp(x, k / 2), k - k / 2); }

// exp(r) for |r| <= 0.35: Taylor to r^13 (the next term is below 2^-57 of the sum)
double sdfb_exp_core(const double r) {
    double p = 1.0lf / 6227020800.0lf;  // 1/13!
    p = fma(p, r, 1.0lf / 479001600.0lf);
    p = fma(p, r, 1.0lf / 39916800.0lf);
    p = fma(p, r, 1.0lf / 3628800.0lf);
    p = fma(p, r, 1.0lf / 362880.0lf);
    p = fma(p, r, 1.0lf / 40320.0lf);
    p = fma(p, r, 1.0lf / 5040.0lf);
    p = fma(p, r, 1.0lf / 720.0lf);
    p = fma(p, r, 1.0lf / 120.0lf);
    p = fma(p, r, 1.0lf / 24.0lf);
    p = fma(p, r, 1.0lf / 6.0lf);
    p = fma(p, r, 0.5lf);
    p = fma(p, r, 1.0lf);
    return fma(p, r, 1.0lf);
}

double sdfb_dexp(const double x) {
    if (isnan(x)) return x;
    if (x > 709.782712893384lf) return sdfb_DINF;
    if (x < -745.2lf) return 0.0lf;
    const double k = floor(x * sdfb_INVLN2 + 0.5lf);
    const double r = (x - k * sdfb_LN2_HI) - k * sdfb_LN2_LO;  // k ln2_hi is exact
    return sdfb_scale2(sdfb_exp_core(r), int(k));
}

double sdfb_dexp2(const double x) {
    if (isnan(x)) return x;
    if (x >= 1024.0lf) return sdfb_DINF;
    if (x < -1075.0lf) return 0.0lf;
    const double k = floor(x + 0.5lf);
    return sdfb_scale2(sdfb_exp_core((x - k) * sdfb_LN2_HI + (x - k) * sdfb_LN2_LO), int(k));
}

// log(m) for m in [sqrt(1/2), sqrt(2)): 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.1716, its
// series to s^23 (the next term is below 2^-58 of the sum)
double sdfb_log_core(const double m) {
    const double s = (m - 1.0lf) / (m + 1.0lf), s2 = s * s;
    double q = 1.0lf / 23.0lf;
    q = fma(q, s2, 1.0lf / 21.0lf);
    q = fma(q, s2, 1.0lf / 19.0lf);
    q = fma(q, s2, 1.0lf / 17.0lf);
    q = fma(q, s2, 1.0lf / 15.0lf);
    q = fma(q, s2, 1.0lf / 13.0lf);
    q = fma(q, s2, 1.0lf / 11.0lf);
    q = fma(q, s2, 1.0lf / 9.0lf);
    q = fma(q, s2, 1.0lf / 7.0lf);
    q = fma(q, s2, 1.0lf / 5.0lf);
    q = fma(q, s2, 1.0lf / 3.0lf);
    return fma(2.0lf * s, s2 * q, 2.0lf * s);
}

// x = m 2^e with m in [sqrt(1/2), sqrt(2))
double sdfb_log_split(const double x, out int e) {
    double m = frexp(x, e);
    if (m < sdfb_SQRT_HALF) {
        m *= 2.0lf;
        e -= 1;
    }
    return m;
}

double sdfb_dlog(const double x) {
    if (isnan(x) || x < 0.0lf) return sdfb_DNAN;
    if (x == 0.0lf) return -sdfb_DINF;
    if (isinf(x)) return x;
    int e;
    const double lm = sdfb_log_core(sdfb_log_split(x, e));
    return double(e) * sdfb_LN2_HI + (lm + double(e) * sdfb_LN2_LO);
}

double sdfb_dlog2(const double x) {
    if (isnan(x) || x < 0.0lf) return sdfb_DNAN;
    if (x == 0.0lf) return -sdfb_DINF;
    if (isinf(x)) return x;
    int e;
    return double(e) + sdfb_log_core(sdfb_log_split(x, e)) * sdfb_INVLN2;
}

// a b = p + err exactly (Dekker's product by Veltkamp's split: llvmpipe's double fma is not
// fused, so fma(a, b, -p) would not give err); precise: no contraction or reassociation
void sdfb_two_prod(const double a, const double b, out double p, out double err) {
    precise double pp = a * b;
    precise double ca = 134217729.0lf * a, cb = 134217729.0lf * b;  // 2^27 + 1
    precise double ah = ca - (ca - a), al = a - ah, bh = cb - (cb - b), bl = b - bh;
    precise double e = ((ah * bh - pp) + ah * bl + al * bh) + al * bl;
    p = pp;
    err = e;
}

// x^y = 2^(y log2 x), the product y (e + l) carried in two parts (each product's rounding
// error exact), so that a large result keeps its last bits (error ~ |y| ulps of l)
double sdfb_dpow(const double x, const double y) {
    if (y == 0.0lf || x == 1.0lf) return 1.0lf;
    if (isnan(x) || isnan(y) || x < 0.0lf) return sdfb_DNAN;
    if (x == 0.0lf) return y > 0.0lf ? 0.0lf : sdfb_DINF;
    if (isinf(x)) return y > 0.0lf ? sdfb_DINF : 0.0lf;
    int e;
    const double l = sdfb_log_core(sdfb_log_split(x, e)) * sdfb_INVLN2;
    double p1, e1, p2, e2;
    sdfb_two_prod(y, double(e), p1, e1);
    sdfb_two_prod(y, l, p2, e2);
    const double t = p1 + p2;
    if (t >= 1024.0lf) return sdfb_DINF;
    if (t < -1075.0lf) return 0.0lf;
    const double k = floor(t + 0.5lf);
    const double r = ((p1 - k) + p2) + (e1 + e2);
    return sdfb_scale2(sdfb_exp_core(r * sdfb_LN2_HI + r * sdfb_LN2_LO), int(k));
}

// sin and cos of r in [-pi/4, pi/4]: Taylor to r^17 and r^18 (the next terms below 2^-60)
double sdfb_sin_core(const double r) {
    const double r2 = r * r;
    double p = -1.0lf / 355687428096000.0lf;  // -1/17!
    p = fma(p, r2, 1.0lf / 1307674368000.0lf);
    p = fma(p, r2, -1.0lf / 6227020800.0lf);
    p = fma(p, r2, 1.0lf / 39916800.0lf);
    p = fma(p, r2, -1.0lf / 362880.0lf);
    p = fma(p, r2, 1.0lf / 5040.0lf);
    p = fma(p, r2, -1.0lf / 120.0lf);
    p = fma(p, r2, 1.0lf / 6.0lf);
    return fma(-r * r2, p, r);
}

double sdfb_cos_core(const double r) {
    const double r2 = r * r;
    double p = 1.0lf / 6402373705728000.0lf;  // 1/18!
    p = fma(p, r2, -1.0lf / 20922789888000.0lf);
    p = fma(p, r2, 1.0lf / 87178291200.0lf);
    p = fma(p, r2, -1.0lf / 479001600.0lf);
    p = fma(p, r2, 1.0lf / 3628800.0lf);
    p = fma(p, r2, -1.0lf / 40320.0lf);
    p = fma(p, r2, 1.0lf / 720.0lf);
    p = fma(p, r2, -1.0lf / 24.0lf);
    p = fma(p, r2, 0.5lf);
    return fma(-r2, p, 1.0lf);
}

// x - k pi/2 and k mod 4 (Cody and Waite's reduction: exact to |x| of about 2^19 pi/2)
double sdfb_reduce(const double x, out int quadrant) {
    const double k = floor(x * sdfb_TWO_OVER_PI + 0.5lf);
    quadrant = int(k - 4.0lf * floor(k * 0.25lf));
    return ((x - k * sdfb_PIO2_1) - k * sdfb_PIO2_2) - k * sdfb_PIO2_3;
}

double sdfb_dsin(const double x) {
    if (isnan(x) || isinf(x)) return sdfb_DNAN;
    int q;
    const double r = sdfb_reduce(x, q);
    const double v = (q & 1) == 0 ? sdfb_sin_core(r) : sdfb_cos_core(r);
    return q >= 2 ? -v : v;
}

double sdfb_dcos(const double x) {
    if (isnan(x) || isinf(x)) return sdfb_DNAN;
    int q;
    const double r = sdfb_reduce(x, q);
    const double v = (q & 1) == 0 ? sdfb_cos_core(r) : sdfb_sin_core(r);
    return (q == 1 || q == 2) ? -v : v;
}

double sdfb_dtan(const double x) {
    if (isnan(x) || isinf(x)) return sdfb_DNAN;
    int q;
    const double r = sdfb_reduce(x, q);
    const double s = sdfb_sin_core(r), c = sdfb_cos_core(r);
    return (q & 1) == 0 ? s / c : -c / s;
}

// atan(x): atan(1/x) = pi/2 - atan(x) above 1, atan(x) = pi/6 + atan((sqrt3 x - 1)/(sqrt3 + x))
// above tan(pi/12), then the series of t in [-tan(pi/12), tan(pi/12)] to t^31 (written out:
// llvmpipe counts every loop iteration against its limit)
double sdfb_datan(const double x) {
    if (isnan(x)) return x;
    double a = abs(x);
    const bool inv = a > 1.0lf;
    if (inv) a = 1.0lf / a;
    const bool shift = a > sdfb_TAN_PI12;
    if (shift) a = fma(a, sdfb_SQRT3, -1.0lf) / (sdfb_SQRT3 + a);
    const double t2 = a * a;
    double p = -1.0lf / 31.0lf;
    p = fma(p, t2, 1.0lf / 29.0lf);
    p = fma(p, t2, -1.0lf / 27.0lf);
    p = fma(p, t2, 1.0lf / 25.0lf);
    p = fma(p, t2, -1.0lf / 23.0lf);
    p = fma(p, t2, 1.0lf / 21.0lf);
    p = fma(p, t2, -1.0lf / 19.0lf);
    p = fma(p, t2, 1.0lf / 17.0lf);
    p = fma(p, t2, -1.0lf / 15.0lf);
    p = fma(p, t2, 1.0lf / 13.0lf);
    p = fma(p, t2, -1.0lf / 11.0lf);
    p = fma(p, t2, 1.0lf / 9.0lf);
    p = fma(p, t2, -1.0lf / 7.0lf);
    p = fma(p, t2, 1.0lf / 5.0lf);
    p = fma(p, t2, -1.0lf / 3.0lf);
    double v = fma(a * t2, p, a);
    if (shift) v = (v + sdfb_PIO6_LO) + sdfb_PIO6_HI;
    if (inv) v = (sdfb_PIO2_HI - v) + sdfb_PIO2_LO;
    return x < 0.0lf ? -v : v;
}

double sdfb_datan(const double y, const double x) {
    if (isnan(x) || isnan(y)) return sdfb_DNAN;
    if (isinf(x) || isinf(y)) {
        const double q = isinf(x) && isinf(y) ? sdfb_PIO2_HI * 0.5lf : isinf(y) ? sdfb_PIO2_HI : 0.0lf;
        const double v = x < 0.0lf ? sdfb_PI_HI - q : q;
        return y < 0.0lf ? -v : v;
    }
    if (x == 0.0lf) return y == 0.0lf ? 0.0lf : (y > 0.0lf ? sdfb_PIO2_HI : -sdfb_PIO2_HI);
    const double t = sdfb_datan(y / x);
    if (x > 0.0lf) return t;
    return y >= 0.0lf ? (t + sdfb_PI_LO) + sdfb_PI_HI : (t - sdfb_PI_LO) - sdfb_PI_HI;
}

double sdfb_dasin(const double x) {
    if (isnan(x) || abs(x) > 1.0lf) return sdfb_DNAN;
    return sdfb_datan(x, sqrt((1.0lf - x) * (1.0lf + x)));
}

double sdfb_dacos(const double x) {
    if (isnan(x) || abs(x) > 1.0lf) return sdfb_DNAN;
    return sdfb_datan(sqrt((1.0lf - x) * (1.0lf + x)), x);
}

// sinh x of |x| < 1/2: its series to x^15 (cancellation-free); cosh and the rest from exp
double sdfb_sinh_small(const double x) {
    const double x2 = x * x;
    double p = 1.0lf / 1307674368000.0lf;  // 1/15!
    p = fma(p, x2, 1.0lf / 6227020800.0lf);
    p = fma(p, x2, 1.0lf / 39916800.0lf);
    p = fma(p, x2, 1.0lf / 362880.0lf);
    p = fma(p, x2, 1.0lf / 5040.0lf);
    p = fma(p, x2, 1.0lf / 120.0lf);
    p = fma(p, x2, 1.0lf / 6.0lf);
    return fma(x * x2, p, x);
}

double sdfb_dsinh(const double x) {
    if (isnan(x)) return x;
    const double a = abs(x);
    double v;
    if (a < 0.5lf) return sdfb_sinh_small(x);
    if (a > 700.0lf) v = sdfb_dexp(a - sdfb_LN2_HI - sdfb_LN2_LO);  // e^a / 2, past exp's range
    else {
        const double e = sdfb_dexp(a);
        v = 0.5lf * (e - 1.0lf / e);
    }
    return x < 0.0lf ? -v : v;
}

double sdfb_dcosh(const double x) {
    if (isnan(x)) return x;
    const double a = abs(x);
    if (a > 700.0lf) return sdfb_dexp(a - sdfb_LN2_HI - sdfb_LN2_LO);
    const double e = sdfb_dexp(a);
    return 0.5lf * (e + 1.0lf / e);
}

double sdfb_dtanh(const double x) {
    if (isnan(x)) return x;
    const double a = abs(x);
    double v;
    if (a > 20.0lf) v = 1.0lf;
    else if (a < 0.5lf) {
        const double s = sdfb_sinh_small(a);
        v = s / sqrt(1.0lf + s * s);  // cosh = sqrt(1 + sinh^2)
    } else {
        const double e = sdfb_dexp(-2.0lf * a);
        v = (1.0lf - e) / (1.0lf + e);
    }
    return x < 0.0lf ? -v : v;
}

double sdfb_dradians(const double d) { return d * (sdfb_PI_HI / 180.0lf); }
double sdfb_ddegrees(const double r) { return r * (180.0lf / sdfb_PI_HI); }

// The vector forms, component by component.
#define SDFB_D1(f) \
    dvec2 f(const dvec2 v) { return dvec2(f(v.x), f(v.y)); } \
    dvec3 f(const dvec3 v) { return dvec3(f(v.x), f(v.y), f(v.z)); } \
    dvec4 f(const dvec4 v) { return dvec4(f(v.x), f(v.y), f(v.z), f(v.w)); }
#define SDFB_D2(f) \
    dvec2 f(const dvec2 a, const dvec2 b) { return dvec2(f(a.x, b.x), f(a.y, b.y)); } \
    dvec3 f(const dvec3 a, const dvec3 b) { return dvec3(f(a.x, b.x), f(a.y, b.y), f(a.z, b.z)); } \
    dvec4 f(const dvec4 a, const dvec4 b) { return dvec4(f(a.x, b.x), f(a.y, b.y), f(a.z, b.z), f(a.w, b.w)); }
SDFB_D1(sdfb_dexp) SDFB_D1(sdfb_dexp2) SDFB_D1(sdfb_dlog) SDFB_D1(sdfb_dlog2)
SDFB_D1(sdfb_dsin) SDFB_D1(sdfb_dcos) SDFB_D1(sdfb_dtan) SDFB_D1(sdfb_datan)
SDFB_D1(sdfb_dasin) SDFB_D1(sdfb_dacos) SDFB_D1(sdfb_dsinh) SDFB_D1(sdfb_dcosh)
SDFB_D1(sdfb_dtanh) SDFB_D1(sdfb_dradians) SDFB_D1(sdfb_ddegrees)
SDFB_D2(sdfb_dpow) SDFB_D2(sdfb_datan)
#undef SDFB_D1
#undef SDFB_D2
