//! The identified linear models of FACTS.md (pressure difference -> joint angle,
//! 100 Hz), with every published digit; numerators are stored as real values
//! (the tables' `b x 1e-5` written as decimal literals `...e-5`, so each is the
//! double nearest to the published decimal).

use crate::tf::TransferFunction;

fn tf(num: &[f64], den: &[f64], delay: usize) -> TransferFunction {
    let num = num.to_vec();
    // The constants below are finite and monic (checked by the tests with
    // `TransferFunction::new`), so the unchecked constructor is sound here.
    TransferFunction::from_parts_unchecked(num, den.to_vec(), delay)
}

/// Set A (identified 10.10.2022, used for the paper), DoF0..DoF3.
///
/// DoF0-2: third-order denominators with a near-integrator real pole
/// (0.9777, 0.99886, 0.98742) and a complex pair near 2 Hz, nd = 0; DoF3 first order, nd = 1.
pub fn set_a() -> [TransferFunction; 4] {
    [
        tf(
            &[
                -0.268873573843934e-5,
                0.385131637331576e-5,
                -0.125365716011132e-5,
            ],
            &[
                1.0,
                -2.826325972883738,
                2.671443292752461,
                -0.844773810216940,
            ],
            0,
        ),
        tf(
            &[
                -0.0256716800018761e-5,
                0.0251562582754755e-5,
                -0.0001010131728973e-5,
            ],
            &[
                1.0,
                -2.852684779432124,
                2.712289393753596,
                -0.859596886153078,
            ],
            0,
        ),
        tf(
            &[
                -0.521835529387435e-5,
                0.967644660616160e-5,
                -0.455002821472975e-5,
            ],
            &[
                1.0,
                -2.910016087943825,
                2.837291889147658,
                -0.927070968646912,
            ],
            0,
        ),
        set_a_dof3(),
    ]
}

fn set_a_dof3() -> TransferFunction {
    tf(
        &[0.877916014980719e-5, -0.724796799103451e-5],
        &[1.0, -0.995558554204924],
        1,
    )
}

/// Set B (01.06.2021, identified on 0-10 Hz), DoF0..DoF3; delays 2, 2, 3, 1;
/// DoF3 as in set A.
pub fn set_b() -> [TransferFunction; 4] {
    [
        tf(
            &[
                -0.62380966054252e-5,
                1.49548544287500e-5,
                -1.33262144624559e-5,
                0.42606532841061e-5,
            ],
            &[
                1.0,
                -2.649479088497819,
                2.429562874042614,
                -0.778762680621906,
            ],
            2,
        ),
        tf(
            &[
                -0.0253445015260062e-5,
                0.0499816049205160e-5,
                -0.0406674530288672e-5,
                0.0108538372707263e-5,
            ],
            &[
                1.0,
                -2.727926418358119,
                2.572126764707656,
                -0.843549359806079,
            ],
            2,
        ),
        tf(
            &[
                -1.87243373940214e-5,
                3.18811256549306e-5,
                -1.54136285983862e-5,
            ],
            &[1.0, -1.761108869843411, 0.768418085460389],
            3,
        ),
        set_a_dof3(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_stable_and_match_facts() {
        for (name, set) in [("A", set_a()), ("B", set_b())] {
            for (i, t) in set.iter().enumerate() {
                let checked =
                    TransferFunction::new(t.num().to_vec(), t.den().to_vec(), t.delay()).unwrap();
                assert_eq!(&checked, t, "set {name} DoF{i}");
                assert!(t.is_stable().unwrap(), "set {name} DoF{i} unstable");
            }
        }
        let a = set_a();
        assert_eq!(a[0].num()[0], -0.268873573843934e-5);
        assert_eq!(a[3].delay(), 1);
        let delays: Vec<usize> = set_b().iter().map(|t| t.delay()).collect();
        assert_eq!(delays, vec![2, 2, 3, 1]);
        // FACTS: near-integrator real poles 0.9777, 0.99886, 0.98742; negative gain DoF0-2.
        for (i, expect) in [0.9777, 0.99886, 0.98742].iter().enumerate() {
            let p = a[i].poles().unwrap();
            let real = p
                .iter()
                .filter(|z| z.im.abs() < 1e-9)
                .map(|z| z.re)
                .fold(0.0, f64::max);
            assert!((real - expect).abs() < 6e-5, "DoF{i} real pole {real}");
            assert!(a[i].dc_gain() < 0.0);
            // One complex pair per DoF.
            let c = p.iter().find(|z| z.im > 1e-9).unwrap();
            let f_hz = c.arg() * crate::tf::SAMPLE_RATE_HZ / (2.0 * std::f64::consts::PI);
            // (FACTS says "near 2 Hz"; the digits give 1.69, 0.64 and 2.00 Hz.)
            assert!((0.5..2.5).contains(&f_hz), "DoF{i} pair at {f_hz} Hz");
        }
    }
}
