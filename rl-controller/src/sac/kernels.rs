//! The learner's numerical kernels, chosen once per process (`--kernels`, `docs/learner.md`).
//!
//! The learner's results depend on which kernels compute them: MKL's products round
//! differently from the `gemm` crate's, and libtorch's vectorised elementwise kernels (the
//! `exp`, `tanh`, `log` of the squashed Gaussian, `normal_` of the policy noise, the Polyak
//! `lerp_`) are compiled once per CPU capability (DEFAULT, AVX2, AVX512) and picked at run time
//! by the CPU, unless `ATEN_CPU_CAPABILITY` names one. So a seed gives one run only where the
//! same kernels run:
//!
//! - [`Kernels::Portable`] (the default): `gemm`'s AVX2/FMA products (its AVX-512 kernels
//!   exist only on nightly Rust), the learner's loops without their AVX-512 paths, libtorch held
//!   to its AVX2 kernels (`ATEN_CPU_CAPABILITY=avx2`) and MKL, which computes the acting
//!   forward's products, to its AVX2 code path (`MKL_CBWR=AVX2,STRICT`). The same on every
//!   x86-64 CPU with AVX2 and FMA; refused (an error at start) on one without. On aarch64 (the
//!   flight board) it is `gemm`'s NEON products and libtorch held to its DEFAULT kernels
//!   (`ATEN_CPU_CAPABILITY=default`, no SVE), the same on every ARMv8 CPU; there is no MKL. An
//!   aarch64 run and an x86-64 run of one seed differ (other kernels), so the lab's run key
//!   names the architecture when it is not x86-64.
//! - [`Kernels::Native`]: what is fastest here: the AVX-512 loops where the CPU has AVX-512;
//!   MKL's products on an Intel CPU with AVX-512, `gemm`'s elsewhere (on an AMD Zen 5 with
//!   AVX-512, MKL's products were slower than `gemm`'s AVX2 ones in every shape the update
//!   computes); libtorch and MKL left to their own choice.
//!
//! The choice is process-wide, as libtorch's is: [`select`] it before the first tensor op.

use std::sync::OnceLock;

pub use child_args::Kernels;

use super::matmul::Backend;

/// The capability libtorch's elementwise kernels are held to under [`Kernels::Portable`].
pub const PORTABLE_ATEN_CPU_CAPABILITY: &str = "avx2";
/// The same on aarch64: the kernels every ARMv8 CPU runs (no SVE).
pub const PORTABLE_ATEN_CPU_CAPABILITY_AARCH64: &str = "default";
/// MKL's conditional numerical reproducibility mode under [`Kernels::Portable`].
pub const PORTABLE_MKL_CBWR: &str = "COMPATIBLE,STRICT";

/// The CPU's features that decide the kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Features {
    /// AVX2.
    pub avx2: bool,
    /// FMA (FMA3).
    pub fma: bool,
    /// AVX-512F.
    pub avx512f: bool,
    /// An aarch64 CPU (the x86 features are then all false).
    pub aarch64: bool,
    /// An Intel CPU (vendor `GenuineIntel`), where MKL's AVX-512 products are the fastest.
    pub intel: bool,
}

impl Features {
    /// This CPU's, read once: the vendor takes a CPUID instruction, which in a virtual
    /// machine traps to the hypervisor, and the targets' Polyak step asks for every layer of
    /// every update ([`lerp_is_fused`]).
    pub fn this_cpu() -> Self {
        static THIS_CPU: OnceLock<Features> = OnceLock::new();
        *THIS_CPU.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                Features {
                    avx2: std::is_x86_feature_detected!("avx2"),
                    fma: std::is_x86_feature_detected!("fma"),
                    avx512f: std::is_x86_feature_detected!("avx512f"),
                    aarch64: false,
                    intel: vendor_is_intel(),
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            Features {
                aarch64: cfg!(target_arch = "aarch64"),
                ..Features::default()
            }
        })
    }

    /// What [`Kernels::Native`] computes the products with: libtorch on an Intel CPU with
    /// AVX-512, `gemm` elsewhere.
    pub fn native_products(self) -> Backend {
        if self.avx512f && self.intel {
            Backend::Libtorch
        } else {
            Backend::Gemm
        }
    }

    /// What [`Kernels::Portable`] needs and these features lack (empty: nothing).
    fn portable_lacks(self) -> Vec<&'static str> {
        let mut lacks = Vec::new();
        if self.aarch64 {
            return lacks;
        }
        if !cfg!(target_arch = "x86_64") {
            lacks.push("x86-64");
        }
        if !self.avx2 {
            lacks.push("AVX2");
        }
        if !self.fma {
            lacks.push("FMA");
        }
        lacks
    }
}

/// Whether the CPU's vendor (CPUID leaf 0) is `GenuineIntel`.
#[cfg(target_arch = "x86_64")]
fn vendor_is_intel() -> bool {
    let r = std::arch::x86_64::__cpuid(0);
    [r.ebx, r.edx, r.ecx]
        .iter()
        .flat_map(|w| w.to_le_bytes())
        .eq(*b"GenuineIntel")
}

/// `--kernels portable` on a CPU that cannot run it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "--kernels portable needs an aarch64 CPU or an x86-64 one with AVX2 and FMA, and this one \
     lacks {lacks}; \
     `--kernels native` runs here anyway, but its runs are reproducible on this CPU only"
)]
pub struct Unsupported {
    /// What the CPU lacks, e.g. `AVX2, FMA`.
    pub lacks: String,
}

/// The kernels in force and what they are made of.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selection {
    /// The choice.
    pub kernels: Kernels,
    /// What computes the learner's matrix products.
    pub products: Backend,
    /// Whether the learner's own loops (ReLU mask, bias, Adam) take their AVX-512 paths.
    pub avx512_loops: bool,
    /// What libtorch's elementwise kernels are held to (`ATEN_CPU_CAPABILITY`; None: the
    /// CPU's own).
    pub aten_cpu_capability: Option<String>,
    /// What MKL is held to (`MKL_CBWR`; None: its own choice).
    pub mkl_cbwr: Option<String>,
}

impl Selection {
    /// `kernels` on a CPU with `features`; the environment variables are what the process
    /// holds for libtorch and MKL (`env`: a variable's value), or will once [`select`] sets
    /// them.
    pub fn for_cpu(
        kernels: Kernels,
        features: Features,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, Unsupported> {
        match kernels {
            Kernels::Portable => {
                let lacks = features.portable_lacks();
                if !lacks.is_empty() {
                    return Err(Unsupported {
                        lacks: lacks.join(", "),
                    });
                }
                if features.aarch64 {
                    return Ok(Selection {
                        kernels,
                        products: Backend::Gemm,
                        avx512_loops: false,
                        aten_cpu_capability: Some(PORTABLE_ATEN_CPU_CAPABILITY_AARCH64.to_owned()),
                        mkl_cbwr: None,
                    });
                }
                Ok(Selection {
                    kernels,
                    products: Backend::Gemm,
                    avx512_loops: false,
                    aten_cpu_capability: Some(PORTABLE_ATEN_CPU_CAPABILITY.to_owned()),
                    mkl_cbwr: Some(PORTABLE_MKL_CBWR.to_owned()),
                })
            }
            Kernels::Native => Ok(Selection {
                kernels,
                products: features.native_products(),
                avx512_loops: features.avx512f,
                aten_cpu_capability: env("ATEN_CPU_CAPABILITY"),
                mkl_cbwr: env("MKL_CBWR"),
            }),
        }
    }
}

static SELECTED: OnceLock<Selection> = OnceLock::new();

/// Chooses the process's kernels: for [`Kernels::Portable`], sets `ATEN_CPU_CAPABILITY` and
/// `MKL_CBWR` (replacing what the environment held), which libtorch and MKL read at their
/// first use. Call it first thing in `main`, before any tensor op and before any other thread
/// starts. A second call changes nothing and returns the first selection.
///
/// # Errors
/// [`Unsupported`] for [`Kernels::Portable`] on a CPU without AVX2 and FMA.
pub fn select(kernels: Kernels) -> Result<Selection, Unsupported> {
    if let Some(s) = SELECTED.get() {
        return Ok(s.clone());
    }
    let s = Selection::for_cpu(kernels, Features::this_cpu(), |k| std::env::var(k).ok())?;
    if kernels == Kernels::Portable {
        for (name, value) in [
            ("ATEN_CPU_CAPABILITY", &s.aten_cpu_capability),
            ("MKL_CBWR", &s.mkl_cbwr),
        ] {
            if let Some(v) = value {
                // SAFETY: called before any other thread of the process starts (the
                // controller's `main`, before the ports, the learner and libtorch's pools),
                // so nothing reads the environment concurrently.
                unsafe { std::env::set_var(name, v) };
            }
        }
    }
    Ok(SELECTED.get_or_init(|| s).clone())
}

/// The kernels in force: [`select`]'s; where nothing was selected (unit tests, benchmarks),
/// portable's products and loops where the CPU has AVX2 and FMA, native's elsewhere, without
/// holding libtorch or MKL to anything.
pub fn active() -> &'static Selection {
    SELECTED.get_or_init(|| {
        let f = Features::this_cpu();
        let none = |_: &str| None;
        let mut s = Selection::for_cpu(Kernels::Portable, f, none)
            .or_else(|_| Selection::for_cpu(Kernels::Native, f, none))
            .unwrap_or(Selection {
                kernels: Kernels::Native,
                products: Backend::Gemm,
                avx512_loops: false,
                aten_cpu_capability: None,
                mkl_cbwr: None,
            });
        if s.kernels == Kernels::Portable {
            s.aten_cpu_capability = std::env::var("ATEN_CPU_CAPABILITY").ok();
            s.mkl_cbwr = std::env::var("MKL_CBWR").ok();
        }
        s
    })
}

/// Whether the learner's loops take their AVX-512 paths (see [`Selection::avx512_loops`]).
#[inline]
#[cfg_attr(
    not(target_arch = "x86_64"),
    expect(dead_code, reason = "the loops' x86-64 paths ask")
)]
pub(crate) fn avx512_loops() -> bool {
    active().avx512_loops
}

/// Whether the learner's loops (ReLU mask, bias, column sums, Adam, the squashed Gaussian's)
/// take their AVX2 builds: wherever the CPU has AVX2, whatever the kernels. Unlike the AVX-512
/// paths this chooses no numbers: a loop built for AVX2 runs the same IEEE operations on each
/// element, in the same order, as its SSE2 build (Rust never fuses a multiply and an add, and
/// the loops reduce nothing across lanes), eight lanes at a time instead of four.
/// (x86-64 only: elsewhere there are no AVX2 builds to take.)
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn avx2_loops() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// Whether libtorch's `lerp_` with a weight below ½ (the targets' Polyak step) computes one
/// fused multiply-add per value, `fma(w, end − self, self)`, in its vector body and its scalar
/// tail alike, so that the learner may compute it itself, fused with the critics' Adam step:
/// where libtorch runs its AVX2 kernels (held to them by `--kernels portable`, or choosing them
/// on a CPU with AVX2 and FMA and no AVX-512). Its DEFAULT kernels round twice; its AVX-512
/// ones are not relied on.
pub(crate) fn lerp_is_fused() -> bool {
    let f = Features::this_cpu();
    f.avx2
        && f.fma
        && match active().aten_cpu_capability.as_deref() {
            Some(c) => c == "avx2",
            None => !f.avx512f,
        }
}

/// The CPU's model name from `/proc/cpuinfo` (empty if it cannot be read).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_owned())
        })
        .unwrap_or_default()
}

/// The record of this machine and the kernels in force, for `run.json`.
pub fn machine() -> run_record::Machine {
    let (f, s) = (Features::this_cpu(), active());
    run_record::Machine {
        cpu_model: cpu_model(),
        avx2: f.avx2,
        fma: f.fma,
        avx512f: f.avx512f,
        kernels: s.kernels.to_string(),
        products: s.products.name().to_owned(),
        avx512_loops: s.avx512_loops,
        aten_cpu_capability: s.aten_cpu_capability.clone(),
        mkl_cbwr: s.mkl_cbwr.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AVX2: Features = Features {
        avx2: true,
        fma: true,
        avx512f: false,
        aarch64: false,
        intel: true,
    };
    const AVX512: Features = Features {
        avx2: true,
        fma: true,
        avx512f: true,
        aarch64: false,
        intel: true,
    };
    const AMD_AVX512: Features = Features {
        intel: false,
        ..AVX512
    };
    const AARCH64: Features = Features {
        avx2: false,
        fma: false,
        avx512f: false,
        aarch64: true,
        intel: false,
    };

    #[test]
    fn portable_on_aarch64_is_gemm_and_libtorchs_default_kernels_without_mkl() {
        let a = Selection::for_cpu(Kernels::Portable, AARCH64, |_| Some("sve256".into())).unwrap();
        assert_eq!((a.products, a.avx512_loops), (Backend::Gemm, false));
        assert_eq!(a.aten_cpu_capability.as_deref(), Some("default"));
        assert_eq!(a.mkl_cbwr, None);
        assert_ne!(
            a,
            Selection::for_cpu(Kernels::Portable, AVX2, none).unwrap()
        );
    }

    fn none(_: &str) -> Option<String> {
        None
    }

    #[test]
    fn portable_is_one_choice_on_every_avx2_fma_cpu() {
        let a = Selection::for_cpu(Kernels::Portable, AVX2, none).unwrap();
        let b = Selection::for_cpu(Kernels::Portable, AVX512, |_| Some("avx512".into())).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.products, Backend::Gemm);
        assert!(!a.avx512_loops);
        assert_eq!(a.aten_cpu_capability.as_deref(), Some("avx2"));
    }

    #[test]
    fn native_is_mkl_and_avx512_on_intel_with_avx512_and_gemm_elsewhere() {
        let n = Selection::for_cpu(Kernels::Native, AVX512, none).unwrap();
        assert_eq!((n.products, n.avx512_loops), (Backend::Libtorch, true));
        let n = Selection::for_cpu(Kernels::Native, AMD_AVX512, none).unwrap();
        assert_eq!((n.products, n.avx512_loops), (Backend::Gemm, true));
        let p = Selection::for_cpu(Kernels::Portable, AMD_AVX512, none).unwrap();
        assert_eq!(
            p,
            Selection::for_cpu(Kernels::Portable, AVX2, none).unwrap()
        );
        let n = Selection::for_cpu(Kernels::Native, AVX2, |_| Some("default".into())).unwrap();
        assert_eq!((n.products, n.avx512_loops), (Backend::Gemm, false));
        assert_eq!(n.aten_cpu_capability.as_deref(), Some("default"));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vendor_read_from_cpuid_is_the_one_linux_reports() {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap();
        let vendor = cpuinfo
            .lines()
            .find_map(|l| l.strip_prefix("vendor_id"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_owned())
            .expect("a vendor_id line");
        assert_eq!(vendor_is_intel(), vendor == "GenuineIntel", "{vendor}");
    }

    #[test]
    fn portable_without_avx2_and_fma_says_what_is_lacking_and_what_runs_anyway() {
        let e = Selection::for_cpu(Kernels::Portable, Features::default(), none).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("lacks AVX2, FMA"), "{text}");
        assert!(
            text.contains("`--kernels native` runs here anyway"),
            "{text}"
        );
        assert!(Selection::for_cpu(Kernels::Native, Features::default(), none).is_ok());
    }
}
