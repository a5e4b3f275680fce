use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use super::panel::{covered, csv_row, sig3, PanelB, BLACK};
use super::plot::{self, Corner, Series, Shape, Style};
use super::tables::{split_csv_line, Group, Quantity, Table, F};
use super::*;
use crate::reduce::QUANTITIES;

/// (dispersity, μp, material, tc) of a synthetic group.
type G = (&'static str, f64, &'static str, f64);

const PHI0S: [f64; 3] = [0.7, 0.8, 0.9];

/// The synthetic constitutive model: I_T → (φ, I_s, μ*).
fn model(mu: f64, it: f64) -> (f64, f64, f64) {
    let phit = 0.84 - 0.03 * mu;
    let phi = phit - 0.3 * it.powf(2.0 / 1.5);
    let is = 1.5 * it.powf(1.2);
    let mus = 0.1 + 0.04 * mu + 0.35 * is / (0.4 + is);
    (phi, is, mus)
}

fn write(dir: &Path, name: &str, text: &str) {
    fs::write(dir.join(name), text).unwrap();
}

/// Writes a plausible reduce directory for the given groups.
fn synth(dir: &Path, groups: &[G]) {
    fs::create_dir_all(dir).unwrap();
    // meshes.csv
    let mut h = String::from(
        "dispersity,mu_p,material,tc,e,phi0,layer,bin,x,y,seeds,grain_samples_min,in_fit",
    );
    for q in QUANTITIES {
        h.push_str(&format!(",{q}_mean,{q}_std"));
    }
    let mut m = h + "\n";
    for &(d, mu, mat, tc) in groups {
        for phi0 in PHI0S {
            for (li, layer) in ["a", "b"].into_iter().enumerate() {
                for bin in 0..10 {
                    let y = -4.5 + bin as f64;
                    let lf = 1.0 + 0.3 * li as f64;
                    let it = 0.25 * (1.3 - phi0) * (0.3 + 0.7 * y.abs() / 4.5) * lf;
                    let (phi, is, mus) = model(mu, it);
                    let tg = 0.002 * (1.0 + (y / 3.0).powi(2)) * (1.2 - phi0) * lf;
                    let p = tg / (it * it);
                    let sg = if y < 0.0 { -1.0 } else { 1.0 };
                    let dxy = sg * is * p.sqrt();
                    let vy = -0.5 * (1.0 - (y / 5.0).powi(2)) / lf;
                    let vals = [
                        ("vx", 0.3 * y / 4.5 * lf),
                        ("vy", vy),
                        ("abs_vy", vy.abs()),
                        ("tg", tg),
                        ("sqrt_2tg", (2.0 * tg).sqrt()),
                        ("phi", phi),
                        (
                            "phi_over_phimax",
                            phi / (std::f64::consts::PI / (2.0 * 3f64.sqrt())),
                        ),
                        ("sxx", -1.1 * p),
                        ("syy", -0.9 * p),
                        ("sxy", -mus * p * sg),
                        ("p", p),
                        ("dxy", dxy),
                        ("i_t", it),
                        ("i_s", is),
                        ("mu_star", mus),
                        ("z", 3.0 + phi),
                        ("no_contact", 0.1),
                        ("dxy_over_sqrt_tg", is / it),
                        ("shear_ratio", mus / (is * is)),
                    ];
                    let in_fit = u8::from(y.abs() < 3.5);
                    m.push_str(&format!(
                        "{d},{mu},{mat},{tc},0.5,{phi0},{layer},{bin},{},{y},3,120,{in_fit}",
                        1.0 + 2.0 * li as f64
                    ));
                    // the columns in reduce's order, each value found by its name
                    for q in QUANTITIES {
                        let v = vals
                            .iter()
                            .find(|(n, _)| *n == q)
                            .map(|(_, v)| *v)
                            .unwrap_or_else(|| panic!("no synthetic value of `{q}`"));
                        let rel = if q == "phi" || q == "phi_over_phimax" {
                            0.003
                        } else {
                            0.03
                        };
                        m.push_str(&format!(",{v},{}", rel * v.abs() + 1e-5));
                    }
                    m.push('\n');
                }
            }
        }
    }
    write(dir, "meshes.csv", &m);
    // curves.csv and fits.json
    let mut cu = String::from("dispersity,mu_p,material,layers,curve,x,y\n");
    let mut fits = Vec::new();
    for &(d, mu, mat, _) in groups {
        let phit = 0.84 - 0.03 * mu;
        for k in 0..=60 {
            let it = 10f64.powf(-3.0 + 3.0 * k as f64 / 60.0);
            let (phi, is, mus) = model(mu, it);
            let rows = [
                ("ab", "eos_t", it, phi),
                ("ab", "eos_s", is, phi),
                ("a", "eos_s", is, phi + 0.003),
                ("b", "eos_s", is, phi - 0.003),
                ("ab", "eos_t_gap", it, phit - phi),
                ("ab", "eos_s_gap", is, phit - phi),
                ("ab", "mu_i", is, mus),
                ("ab", "mu_power", is, 0.1 + 0.04 * mu + 0.5 * is.powf(0.6)),
                ("ab", "derived_dxy_tg", phi, is / it),
                ("ab", "kinetic_dxy_tg", phi, 0.9 * is / it),
                ("ab", "shear_divergence", phi, mus / (is * is)),
                ("ab", "shear_divergence_gap", phit - phi, mus / (is * is)),
            ];
            for (l, c, x, y) in rows {
                cu.push_str(&format!("{d},{mu},{mat},{l},{c},{x},{y}\n"));
            }
        }
        let fit = |layers: &str,
                   fit: &str,
                   x: &str,
                   y: &str,
                   params: &[(&str, f64)],
                   status: &str| {
            let ps: Vec<String> = params
                .iter()
                .map(|(n, v)| format!(r#"{{"name":"{n}","value":{v},"error":{}}}"#, v.abs() * 0.02))
                .collect();
            format!(
                r#"{{"dispersity":"{d}","mu_p":{mu},"material":"{mat}","layers":"{layers}","fit":"{fit}","x":"{x}","y":"{y}","formula":"phi = phi_T - a_T I_T^(2/alpha_T)","params":[{}],"fixed":[{{"name":"mu_s","value":0.0}}],"chi2":1.5,"dof":40,"reduced_chi2":null,"points":44,"status":"{status}"}}"#,
                ps.join(",")
            )
        };
        fits.push(fit(
            "ab",
            "eos_t",
            "i_t",
            "phi",
            &[("phi_T", phit), ("a_T", 0.3), ("alpha_T", 1.5)],
            "ok",
        ));
        fits.push(fit(
            "ab",
            "eos_s",
            "i_s",
            "phi",
            &[("phi_s", phit), ("a_s", 0.2), ("alpha_s", 1.8 - 0.1 * mu)],
            "ok",
        ));
        fits.push(fit(
            "a",
            "eos_s",
            "i_s",
            "phi",
            &[("phi_s", phit + 0.003), ("a_s", 0.2), ("alpha_s", 1.8)],
            "ok",
        ));
        fits.push(fit(
            "ab",
            "mu_i",
            "i_s",
            "mu_star",
            &[("mu_s", 0.1), ("mu_2", 0.45), ("I_0", 0.4)],
            "ok",
        ));
        fits.push(fit(
            "ab",
            "mu_power",
            "i_s",
            "mu_star",
            &[("mu_s", 0.1), ("b", 0.5), ("n", 0.6)],
            "ok",
        ));
        fits.push(fit(
            "a",
            "mu_power",
            "i_s",
            "mu_star",
            &[],
            "did not converge after 200 iterations",
        ));
    }
    write(dir, "curves.csv", &cu);
    write(dir, "fits.json", &format!("[{}]", fits.join(",\n")));
    // tg_center.csv
    let mut tg = String::from("dispersity,mu_p,material,tc,phi0,seed,t,tg\n");
    for &(d, mu, mat, tc) in groups {
        for phi0 in PHI0S {
            for seed in [2, 1] {
                for k in 0..=150 {
                    let t = 2.0 * k as f64;
                    let v = 0.003
                        * (1.2 - phi0)
                        * (1.0 + 2.0 * (-t / 30.0).exp())
                        * (1.0 + 0.1 * (t / 7.0 + seed as f64 + mu).sin());
                    tg.push_str(&format!("{d},{mu},{mat},{tc},{phi0},{seed},{t},{v}\n"));
                }
            }
        }
    }
    write(dir, "tg_center.csv", &tg);
    // ejecta.csv
    let mut ej = String::from("dispersity,mu_p,material,phi0,angle_lo,angle_hi,count,fraction\n");
    for &(d, mu, mat, _) in groups {
        for phi0 in PHI0S {
            let counts: Vec<f64> = (0..36)
                .map(|b| {
                    let c = -87.5 + 5.0 * b as f64;
                    (1000.0 * (-((c - 20.0 - 10.0 * mu) / (25.0 + 10.0 * phi0)).powi(2)).exp())
                        .round()
                })
                .collect();
            let total: f64 = counts.iter().sum();
            for (b, n) in counts.iter().enumerate() {
                let lo = -90.0 + 5.0 * b as f64;
                ej.push_str(&format!(
                    "{d},{mu},{mat},{phi0},{lo},{},{n},{}\n",
                    lo + 5.0,
                    n / total
                ));
            }
        }
    }
    write(dir, "ejecta.csv", &ej);
    // snapshot: a wall column and a small jet block
    let mut gr = String::from("x,y,r,species,kind\n");
    let mut centres = Vec::new();
    for k in 0..9 {
        let y = -4.0 + k as f64;
        gr.push_str(&format!("-0.5,{y},0.5,0,wall\n"));
        centres.push((-0.5, y));
    }
    for i in 0..5 {
        for j in 0..8 {
            let x = 0.45 + 0.9 * i as f64;
            let y = -3.5 + j as f64 + if i % 2 == 1 { 0.3 } else { 0.0 };
            let sp = (i + j) % 2;
            let r = if sp == 0 { 0.5 } else { 0.4 };
            gr.push_str(&format!("{x},{y},{r},{sp},jet\n"));
            centres.push((x, y));
        }
    }
    write(dir, "snapshot_grains.csv", &gr);
    let mut co = String::from("x0,y0,x1,y1,force\n");
    let mut n = 0;
    'outer: for a in 0..centres.len() {
        for b in a + 1..centres.len() {
            let (p, q) = (centres[a], centres[b]);
            if ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt() < 1.05 {
                let f = 1.0 + ((n * 37) % 11) as f64 * 0.3;
                co.push_str(&format!("{},{},{},{},{f}\n", p.0, p.1, q.0, q.1));
                n += 1;
                if n == 40 {
                    break 'outer;
                }
            }
        }
    }
    write(dir, "snapshot_contacts.csv", &co);
    write(
        dir,
        "snapshot.json",
        r#"{"dispersity":"bi","mu_p":0.0,"material":"soft","phi0":0.9,"seed":1,"t":300.0}"#,
    );
    write(dir, "steady.csv", "ignored\n");
}

const ONE: [G; 1] = [("bi", 0.0, "soft", 0.1)];

#[test]
fn deterministic_and_skips() {
    let tmp = tempfile::tempdir().unwrap();
    let red = tmp.path().join("reduce");
    synth(&red, &ONE);
    let (o1, o2) = (tmp.path().join("f1"), tmp.path().join("f2"));
    let r1 = write_all(&red, &o1).unwrap();
    let r2 = write_all(&red, &o2).unwrap();
    assert_eq!(r1, r2);
    let expect = [
        "fig01_snapshot",
        "fig02_profiles_tg_phi_bi_mu0_soft",
        "fig03_stress_profiles_bi_mu0_soft",
        "fig04_eos_bi_mu0_soft",
        "fig05_dxy_tg_bi_mu0_soft",
        "fig06_mu_bi_mu0_soft",
        "fig07_shear_bi_mu0_soft",
        "fig10_tg_series",
        "fig11_velocity_profiles_bi_mu0_soft",
        "fig12_ejecta",
    ];
    assert_eq!(r1.written, expect);
    let reason = |stem: &str| {
        r1.skipped
            .iter()
            .find(|(s, _)| s == stem)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| panic!("{stem} not skipped: {:?}", r1.skipped))
    };
    assert!(reason("fig08_eos_per_mu_bi").contains("several μp"));
    assert!(reason("fig09_mu_per_mu").contains("several groups"));
    for stem in &r1.written {
        for ext in ["csv", "svg"] {
            let a = fs::read(o1.join(format!("{stem}.{ext}"))).unwrap();
            let b = fs::read(o2.join(format!("{stem}.{ext}"))).unwrap();
            assert!(a == b, "{stem}.{ext} differs");
            assert!(a.len() > 100, "{stem}.{ext} is tiny");
        }
        let a = plot::decode_png_rgb(&fs::read(o1.join(format!("{stem}.png"))).unwrap()).unwrap();
        let b = plot::decode_png_rgb(&fs::read(o2.join(format!("{stem}.png"))).unwrap()).unwrap();
        assert!(a == b, "{stem}.png pixels differ");
    }
    // no temporary files left behind
    for e in fs::read_dir(&o1).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.starts_with('.'), "left {name}");
    }
    // the CSV holds the drawn data, fit curves included
    let csv = fs::read_to_string(o1.join("fig04_eos_bi_mu0_soft.csv")).unwrap();
    assert!(csv.starts_with("panel,series,x,y,y_err\n"));
    assert!(csv.contains("eos_t_gap"));
    assert!(csv.contains("φ\u{303}0 = 0.9"));
    assert!(csv
        .lines()
        .any(|l| l.starts_with("eos_t,fit (a+b)") || l.starts_with("eos_t,\"fit (a+b)")));
}

#[test]
fn the_inset_goes_where_it_hides_no_data_and_not_the_legend() {
    let dots = |pts: Vec<(f64, f64)>| {
        let style = Style::Markers {
            color: BLACK,
            shape: Shape::Circle,
        };
        Series::new("data", style, pts)
    };
    // Points along the diagonal, none near its middle: the upper-left and
    // lower-right corners are free, the other two are not.
    let diagonal: Vec<(f64, f64)> = (0..20)
        .filter(|k| !(7..13).contains(k))
        .map(|k| (k as f64, k as f64))
        .collect();
    for (legend, asked) in [
        (Corner::UpperRight, Corner::LowerLeft),
        (Corner::UpperLeft, Corner::UpperLeft),
        (Corner::LowerRight, Corner::UpperRight),
    ] {
        let mut p = PanelB::new("t", "t", "x", "y");
        p.push("d", true, dots(diagonal.clone()));
        let mut ins = PanelB::new("i", "", "a", "b");
        ins.push("i", false, dots(vec![(1.0, 1.0), (2.0, 3.0)]));
        p.inset = Some(Box::new(ins));
        p.panel.inset_corner = asked;
        p.panel.legend = Some(legend);
        let size = p.place_legend((600.0, 450.0), 1.0);
        p.place_inset(size);
        let (pts, xr, yr) = p.frame().unwrap();
        let (l, c) = (p.panel.legend.unwrap(), p.panel.inset_corner);
        assert!(
            matches!(l, Corner::UpperLeft | Corner::LowerRight),
            "legend at {l:?}"
        );
        assert_ne!(c, l, "the inset over the legend");
        let f = p.panel.inset_size + 0.03;
        assert_eq!(
            covered(&pts, &xr, &yr, c, f, f),
            0,
            "the inset at {c:?} hides data"
        );
    }
}

#[test]
fn malformed_meshes_names_file_and_column() {
    let tmp = tempfile::tempdir().unwrap();
    let red = tmp.path().join("reduce");
    synth(&red, &ONE);
    let text = fs::read_to_string(red.join("meshes.csv")).unwrap();
    let header = text.lines().next().unwrap();
    let drop = header.split(',').position(|h| h == "tg_mean").unwrap();
    let cut: String = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l
                .split(',')
                .enumerate()
                .filter(|(i, _)| *i != drop)
                .map(|(_, f)| f)
                .collect();
            f.join(",") + "\n"
        })
        .collect();
    write(&red, "meshes.csv", &cut);
    let err = write_all(&red, &tmp.path().join("out")).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("reduce/meshes.csv"), "{msg}");
    assert!(msg.contains("no column `tg_mean`"), "{msg}");
    assert!(msg.contains("rerun granjet reduce"), "{msg}");
    // a bad number names the line and column
    write(
        &red,
        "meshes.csv",
        &text.replacen(",0.5,0.7,a,0,", ",0.5,zz,a,0,", 1),
    );
    let msg = write_all(&red, &tmp.path().join("out"))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("line 2: column `phi0`: `zz` is not a number"),
        "{msg}"
    );
    // bad JSON is an error too
    write(&red, "meshes.csv", &text);
    write(&red, "fits.json", "[{\"dispersity\": 1");
    let msg = write_all(&red, &tmp.path().join("out"))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("fits.json: bad JSON"), "{msg}");
}

#[test]
fn missing_inputs_skip_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let red = tmp.path().join("reduce");
    synth(&red, &ONE);
    for f in ["ejecta.csv", "snapshot.json", "curves.csv", "tg_center.csv"] {
        fs::remove_file(red.join(f)).unwrap();
    }
    let r = write_all(&red, &tmp.path().join("out")).unwrap();
    assert_eq!(
        r.written,
        [
            "fig02_profiles_tg_phi_bi_mu0_soft",
            "fig03_stress_profiles_bi_mu0_soft",
            "fig11_velocity_profiles_bi_mu0_soft"
        ]
    );
    let reasons: BTreeMap<&str, &str> = r
        .skipped
        .iter()
        .map(|(s, r)| (s.as_str(), r.as_str()))
        .collect();
    assert!(reasons["fig01_snapshot"].contains("snapshot.json"));
    assert!(reasons["fig04_eos"].contains("curves.csv"));
    assert!(reasons["fig12_ejecta"].contains("ejecta.csv"));
    assert!(reasons["fig10_tg_series"].contains("tg_center.csv"));
    // an empty directory writes nothing and skips everything
    let empty = tmp.path().join("empty");
    fs::create_dir_all(&empty).unwrap();
    let r = write_all(&empty, &tmp.path().join("out2")).unwrap();
    assert!(r.written.is_empty());
    assert_eq!(r.skipped.len(), 12);
    // a header-only meshes.csv skips the mesh figures with a reason
    let text = fs::read_to_string(red.join("meshes.csv")).unwrap();
    write(&empty, "meshes.csv", text.lines().next().unwrap());
    let r = write_all(&empty, &tmp.path().join("out3")).unwrap();
    assert!(r.written.is_empty());
    assert!(r
        .skipped
        .iter()
        .any(|(s, why)| s == "fig02_profiles_tg_phi" && why.ends_with("meshes.csv has no rows")));
}

#[test]
fn csv_reader_handles_quotes() {
    assert_eq!(
        split_csv_line("a,\"b,c\",\"d \"\"e\"\"\",").unwrap(),
        ["a", "b,c", "d \"e\"", ""]
    );
    assert!(split_csv_line("\"open").is_err());
    assert!(split_csv_line("\"a\"b").is_err());
    let t = Table::parse(Path::new("x.csv"), "a,b\r\n1,NaN\r\n\r\n2,\n").unwrap();
    assert_eq!(t.rows.len(), 2);
    assert!(t.num(&t.rows[0], 1).unwrap().is_nan());
    assert!(t.num(&t.rows[1], 1).unwrap().is_nan());
    let e = Table::parse(Path::new("x.csv"), "a,b\n1\n").err().unwrap();
    assert!(e.to_string().contains("line 2: 1 fields"));
    let mut s = String::new();
    csv_row(&mut s, &["p", "μp = 0, soft", "q\"x"]);
    assert_eq!(s, "p,\"μp = 0, soft\",\"q\"\"x\"\n");
    assert_eq!(sig3(0.84123), "0.841");
    assert_eq!(sig3(1234.6), "1235");
    assert_eq!(sig3(-0.000123456), "\u{2212}0.000123");
    let g = Group {
        dispersity: "bi".into(),
        mu_p: F(0.2),
        material: "soft/x".into(),
    };
    assert_eq!(g.stem(), "bi_mu0p2_soft-x");
}

#[test]
fn every_quantity_a_figure_draws_is_one_reduce_writes() {
    // Figures ask for quantities by name; each name must be one of the
    // quantities of reduce's `meshes.csv`, as reduce itself lists them.
    for q in Quantity::ALL {
        assert!(
            QUANTITIES.contains(&q.name()),
            "a figure draws `{}`, a quantity reduce's meshes.csv does not have",
            q.name()
        );
    }
}
