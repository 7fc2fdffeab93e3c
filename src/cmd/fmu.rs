//! `pida fmu`: the plant packaged as an FMU (FMI 2 CS+ME or FMI 3 CS), or the cross-check layouts.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// `pida fmu`'s arguments.
#[derive(clap::Args)]
pub struct FmuArgs {
    /// The built cdylib (default: libfmu.so next to this executable).
    #[arg(long)]
    pub lib: Option<PathBuf>,
    /// The archive to write (default: quadcopter.fmu, or quadcopter-fmi3.fmu with --fmi 3).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The FMI version: 2 or 3.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub fmi: u8,
    /// Write instead the fmi-cross-check layouts under DIR, fmus/2.0/cs/linux64/… and
    /// fmus/3.0/cs/x86_64-linux/… (pida-cosim/<version>/quadcopter/), each with the FMU, an input
    /// signal, the reference result produced by running the FMU, the experiment (_ref.opt) and a
    /// ReadMe.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "fmi"])]
    pub cross_check: Option<PathBuf>,
    /// Package the FMU for an airframe (a name: paper, crazyflie, hummingbird; or an airframe
    /// file): every parameter starts from its values (default archive quadcopter-<name>.fmu).
    #[arg(long, value_name = "NAME|FILE", conflicts_with = "cross_check")]
    pub airframe: Option<String>,
    /// Package a component of the loop instead of the plant: a controller of the line-up
    /// (--controller, --gains) or an estimator (--estimator), built for --scenario, as an FMI 2.0
    /// Co-Simulation FMU, or with --fmi 3 its FMI 3.0 Co-Simulation twin (default archive
    /// pida-controller-<controller>.fmu or pida-estimator-<estimator>.fmu, -fmi3.fmu for the twin;
    /// docs/fmi-components.md).
    #[arg(long, value_enum, conflicts_with_all = ["cross_check", "airframe"])]
    pub component: Option<ComponentRole>,
    /// The component's scenario: its model of the vehicle, period, noise and initial belief (hover flies
    /// open loop: its controller is the hover trim).
    #[arg(
        long,
        value_name = "NAME|FILE",
        default_value = "hover",
        requires = "component"
    )]
    pub scenario: String,
    /// The controller (with --component controller; default pida with the paper's gains).
    #[arg(long, requires = "component")]
    pub controller: Option<controller::ControllerKind>,
    /// The controller's gains file (any controller's).
    #[arg(long, value_name = "FILE", requires = "component")]
    pub gains: Option<PathBuf>,
    /// The estimator: the filter of --component estimator, or the one a controller flies beside
    /// (the cascade and SE(3) take velocities only from one that estimates them).
    #[arg(long, default_value = "none", requires = "component")]
    pub estimator: sim::EstimatorKind,
}

/// Which component `pida fmu --component` packages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ComponentRole {
    /// r_k and x̂_k in, u_k out.
    Controller,
    /// y_k and the applied thrust in, x̂_k out.
    Estimator,
}

/// Packages a component FMU.
fn component(a: &FmuArgs, role: ComponentRole) -> Result<()> {
    let lib = match &a.lib {
        Some(l) => l.clone(),
        None => flight::fmu_component::built_library().context(
            "no built libcomponent_fmu.so beside this executable: build it with `cargo build --release -p component-fmu` or pass --lib",
        )?,
    };
    let scenario = scenario::Scenario::load(&a.scenario)?;
    let (role, gains, default) = match role {
        ComponentRole::Controller => {
            let (g, _) = flight::load_controller(a.controller, a.gains.as_deref())?;
            let name = format!("pida-controller-{}.fmu", g.kind().name());
            (fmu_component::Role::Controller, Some(g.to_toml_string()), name)
        }
        ComponentRole::Estimator => {
            if a.controller.is_some() || a.gains.is_some() {
                anyhow::bail!("--component estimator takes no --controller or --gains");
            }
            let name = format!("pida-estimator-{}.fmu", a.estimator.name());
            (fmu_component::Role::Estimator, None, name)
        }
    };
    let config = fmu_component::ComponentConfig {
        format: fmu_component::config::FORMAT,
        role,
        scenario,
        gains,
        estimator: a.estimator,
    };
    let (version, default) = match a.fmi {
        3 => (
            fmu_host::package::FmiVersion::Three,
            fmu_component::xml::fmi3_archive(&default),
        ),
        _ => (fmu_host::package::FmiVersion::Two, default),
    };
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(default));
    flight::fmu_component::write_component_fmu_as(&lib, &out, &config, version)?;
    println!(
        "wrote {} (FMI {} CS, {}, {} {})",
        out.display(),
        a.fmi,
        role.model_identifier(),
        if a.fmi == 3 { "instantiation token" } else { "GUID" },
        fmu_component::xml::guid_of(&config)
    );
    Ok(())
}

/// Packages the FMU (or writes the cross-check layouts).
pub fn run(a: FmuArgs) -> Result<()> {
    if let Some(role) = a.component {
        return component(&a, role);
    }
    let FmuArgs {
        lib,
        out,
        fmi,
        cross_check,
        airframe,
        ..
    } = a;
    let lib = match lib {
        Some(l) => l,
        // Where `cargo build` puts it (beside `pida`) or, under `cargo test`, in deps.
        None => fmu_host::package::built_library().context(
            "no built libfmu.so beside this executable: build it with `cargo build --release -p fmu` or pass --lib",
        )?,
    };
    if let Some(dir) = cross_check {
        for model in fmu_host::cross_check::write_layouts(&lib, &dir)? {
            println!(
                "wrote the cross-check layout {} (GUID {})",
                model.display(),
                fmu::xml::guid()
            );
        }
        return Ok(());
    }
    let (version, default) = if fmi == 3 {
        (fmu_host::package::FmiVersion::Three, fmu::fmi3::xml::ARCHIVE)
    } else {
        (fmu_host::package::FmiVersion::Two, "quadcopter.fmu")
    };
    let airframe = airframe
        .map(|a| -> Result<_> {
            let af = scenario::Airframe::load(&a)?;
            let params = af.apply(&fmu::airframe::Params::default(), &a)?;
            Ok((af.name, params))
        })
        .transpose()?;
    let out = out.unwrap_or_else(|| match &airframe {
        Some((name, _)) => PathBuf::from(default.replace(".fmu", &format!("-{name}.fmu"))),
        None => PathBuf::from(default),
    });
    let params = airframe.as_ref().map(|(_, p)| p);
    fmu_host::package::write_fmu_airframe(&lib, &out, version, params)?;
    let guid = fmu::airframe::expected_guid(params);
    match &airframe {
        Some((name, _)) => println!(
            "wrote {} (FMI {fmi}, airframe {name}, GUID {guid})",
            out.display()
        ),
        None => println!("wrote {} (FMI {fmi}, GUID {guid})", out.display()),
    }
    Ok(())
}
