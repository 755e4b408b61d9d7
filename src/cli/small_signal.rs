//! `voicecoil small-signal`: fit the linear, L2R2 and creep parameters to a measured
//! small-signal set (numpy npz of U, I, V spectra, or a folder of Klippel LPM exports), print
//! the parameters and the error per model variant, write a preset fragment.

use std::path::PathBuf;
use voicecoil::small_signal::fit::{
    fit_all, BandError, FitBands, Fitted, Param, SmallSignalFitOptions, Variant,
};
use voicecoil::small_signal::lpm::{read_lpm_dir, KlippelTs};
use voicecoil::small_signal::{fragment::preset_fragment, npz::read_npz, SmallSignalData};

/// `voicecoil small-signal`.
#[derive(clap::Args, Debug, Clone)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["npz", "lpm_dir"])))]
pub struct SmallSignalArgs {
    /// numpy archive with complex spectra `f_axis`, `U`, `I` and optionally `V` (velocity, m/s).
    #[arg(long)]
    pub npz: Option<PathBuf>,
    /// Folder of Klippel LPM exports: |Z(f)| and |X/U(f)| text files (their `Measured` curves).
    #[arg(long)]
    pub lpm_dir: Option<PathBuf>,
    /// Impedance band fitted, `LO,HI` in Hz (default 20,10000 for npz, 2,1500 for LPM).
    #[arg(long)]
    pub z_band: Option<String>,
    /// Velocity/displacement band fitted, `LO,HI` in Hz; keep it below cone break-up
    /// (default 20,1000 for npz, 5,150 for LPM).
    #[arg(long)]
    pub motion_band: Option<String>,
    /// Klippel TS list (`name = value` lines) to print beside the fit, e.g. `*_Klippel_TS.txt`.
    #[arg(long)]
    pub reference_ts: Option<PathBuf>,
    /// Variant written to --out: `le`, `l2r2` or `creep`.
    #[arg(long, default_value = "creep")]
    pub variant: String,
    /// Write the preset fragment (TOML `[driver]` and `[creep]` keys) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Most residual evaluations per variant.
    #[arg(long, default_value_t = 400)]
    pub max_evaluations: usize,
}

fn parse_band(
    text: &Option<String>,
    default: (f64, f64),
    flag: &str,
) -> Result<(f64, f64), String> {
    let Some(t) = text else { return Ok(default) };
    let parts: Vec<f64> = t
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{flag}: `{t}` is not LO,HI in Hz"))?;
    match parts.as_slice() {
        [lo, hi] if *lo > 0.0 && hi > lo => Ok((*lo, *hi)),
        _ => Err(format!("{flag}: `{t}` must be LO,HI with 0 < LO < HI (Hz)")),
    }
}

fn error_label(e: &BandError) -> String {
    format!(
        "|{}| {:.0}–{:.0} Hz",
        e.kind.label(),
        e.band_hz.0,
        e.band_hz.1
    )
}

fn print_tables(data: &SmallSignalData, fits: &[Fitted], reference: Option<&KlippelTs>) {
    println!("source: {}", data.source);
    println!(
        "(± = standard error from the fit's Jacobian, a lower bound; Kms with creep = locked)"
    );
    let mut head = format!("{:<10} {:<5}", "parameter", "unit");
    for f in fits {
        head += &format!(" {:>20}", f.variant.label());
    }
    if reference.is_some() {
        head += &format!(" {:>12}", "reference");
    }
    println!("{head}");
    let last = fits.last().map_or(&[][..], |f| &f.params[..]);
    let ref_model = reference.map(KlippelTs::to_model);
    for &(p, _, _) in last {
        let (name, unit) = p.name_unit();
        let mut line = format!("{name:<10} {unit:<5}");
        for f in fits {
            match f.params.iter().find(|(q, _, _)| *q == p) {
                Some(&(_, v, rel)) => {
                    line += &format!(" {:>11.4} ±{:>5.2}% ", p.display(v), 100.0 * rel)
                }
                None => line += &format!(" {:>20}", "—"),
            }
        }
        if let Some(m) = &ref_model {
            let v = match p {
                Param::Re => Some(m.re_ohm),
                Param::Le => Some(m.le_h),
                Param::Bl => Some(m.bl_n_per_a),
                Param::Mms => Some(m.mms_kg),
                Param::Kms => Some(m.kms_n_per_m),
                Param::Rms => Some(m.rms_kg_per_s),
                _ => None,
            };
            line += &v.map_or(format!(" {:>12}", "—"), |v| {
                format!(" {:>12.4}", p.display(v))
            });
        }
        println!("{line}");
    }
    for (name, get) in [
        (
            "fs Hz",
            (|f: &Fitted| f.set.model.fs_hz()) as fn(&Fitted) -> f64,
        ),
        ("Qms", |f: &Fitted| f.set.model.qms()),
        ("Qes", |f: &Fitted| f.set.model.qes()),
    ] {
        let mut line = format!("{name:<16}");
        for f in fits {
            line += &format!(" {:>11.4}{:9}", get(f), "");
        }
        println!("{line}");
    }
    println!("\nerror (RMS over log f of |model|/|measured| − 1; phase RMS where measured)");
    let Some(first) = fits.first() else { return };
    for (k, e0) in first.errors.iter().enumerate() {
        let mut line = format!("{:<24}", error_label(e0));
        for f in fits {
            let e = &f.errors[k];
            let phase = e
                .rms_phase_deg
                .map_or(String::new(), |p| format!(" {p:5.2}°"));
            line += &format!(" {:>8.2} %{:<7}", e.rms_magnitude_pct, phase);
        }
        println!("{line}");
    }
    let mut line = format!("{:<24}", "weighted cost ½Σr²");
    for f in fits {
        line += &format!(" {:>10.3e}{:6}", f.cost.1, "");
    }
    println!("{line}");
}

/// Runs `voicecoil small-signal`.
pub fn run(args: &SmallSignalArgs) -> Result<(), String> {
    let (data, z_default, m_default) = match (&args.npz, &args.lpm_dir) {
        (Some(p), _) => (
            read_npz(p).map_err(|e| e.to_string())?,
            (20.0, 10_000.0),
            (20.0, 1000.0),
        ),
        (None, Some(d)) => (
            read_lpm_dir(d).map_err(|e| e.to_string())?,
            (2.0, 1500.0),
            (5.0, 150.0),
        ),
        (None, None) => return Err("give --npz FILE or --lpm-dir DIR".into()),
    };
    let variant = Variant::from_key(&args.variant)
        .ok_or_else(|| format!("--variant: `{}` is not le, l2r2 or creep", args.variant))?;
    let opts = SmallSignalFitOptions {
        bands: FitBands {
            impedance_hz: parse_band(&args.z_band, z_default, "--z-band")?,
            motion_hz: parse_band(&args.motion_band, m_default, "--motion-band")?,
        },
        max_evaluations: args.max_evaluations,
    };
    let reference = args
        .reference_ts
        .as_deref()
        .map(KlippelTs::read)
        .transpose()
        .map_err(|e| e.to_string())?;
    let fits = fit_all(&data, &opts).map_err(|e| e.to_string())?;
    print_tables(&data, &fits, reference.as_ref());
    if let Some(path) = &args.out {
        let chosen = fits
            .iter()
            .find(|f| f.variant == variant)
            .ok_or("internal: variant not fitted")?;
        voicecoil::report::table::ensure_parent(path).map_err(|e| e.to_string())?;
        super::compare::write_file(path, &preset_fragment(chosen, &data.source))?;
        println!("\nwrote {} ({})", path.display(), variant.label());
    }
    Ok(())
}
