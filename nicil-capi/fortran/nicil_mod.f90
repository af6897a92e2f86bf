!----------------------------------------------------------------------!
! nicil_mod.f90: Fortran 2003 (iso_c_binding) interface to nicil-capi, !
! the C ABI of the Rust port of NICIL 2.1.1 (Wurster 2016, 2021).      !
!                                                                      !
! It mirrors NICIL's own module so that a Phantom-like code switches   !
! with minimal edits: `use nicil`, then the same calling sequence.     !
!                                                                      !
!   call nicil_initialise(utime,udist,umass,unit_Bfield,ierr)          !
!   allocate(nden(n_nden,npart)); nden = 0.  ! n_nden is set at init   !
!   call nicil_update_nimhd(0,eta_ohm,eta_hall,eta_ambi,B,rho,T,       !
!                           nden(:,i),ierrlist,data_out)               !
!   call nicil_get_dt_nimhd(dtohm,dthall,dtambi,h,eta_ohm,eta_hall,    !
!                           eta_ambi)                                  !
!   call nicil_get_dudt_nimhd(dudt,eta_ohm,eta_ambi,rho,J,B)           !
!   if (any(ierrlist(1:n_fatal) > 0) .or. ierrlist(ierr_input) > 0)    !
!      call nicil_translate_error(ierrlist,.true.)                     !
!                                                                      !
! Build: gfortran -c nicil-capi/fortran/nicil_mod.f90 ; link the code  !
! with libnicil_capi.a -lpthread -ldl -lm (or -lnicil_capi).           !
!----------------------------------------------------------------------!
! Mapping from NICIL 2.1.1 names (same name = same meaning and units):
!
!  NICIL                          | here                               | C API (nicil.h)
!  -------------------------------+------------------------------------+-------------------------------
!  nicil_initialise(utime,udist,  | same; optional config_file /       | nicil_new_default,
!    umass,unit_Bfield,ierr,      |  config_toml (flat TOML of NICIL's |  nicil_new_from_file,
!    iprint,iprintw,nden0)        |  parameter names) replace setting  |  nicil_new_from_toml,
!                                 |  module variables before the call  |  nicil_suggested_state
!  module variables use_ohm, fdg, | keys of config_toml / config_file  | (same keys)
!    zeta_cgs, NRtol, ... , na    |  e.g. 'use_hall = false' 'na = 10' |
!  n_nden (parameter, 11+2na)     | n_nden (protected, set at init)    | nicil_state_size
!  n_data_out (parameter, 22+3na) | n_data_out (protected, set at init)| -
!  n_warn, ierr_* (16 entries)    | same indices 1..16, plus           | NicilDiagnostics fields
!                                 |  17 = ierr_input (rejected input)  |  (+ status codes)
!  nicil_update_nimhd(icall,eta_  | same arguments; optional itry,     | icall 0: nicil_update
!    ohm,eta_hall,eta_ambi,Bfield,|  fdg_in, and ierr (C status code)  | icall 1: nicil_update_ionisation
!    rho,T,nden_save,ierrlist,    |                                    | icall 2: nicil_coefficients
!    data_out,itry,fdg_in)        |                                    | fdg_in: nicil_update_with_dust
!  nicil_get_dt_nimhd             | same                               | nicil_timesteps
!  nicil_get_dudt_nimhd           | same                               | nicil_heating_rate
!  nicil_get_halldrift            | same                               | nicil_drift_velocities
!  nicil_get_ambidrift            | same                               | nicil_drift_velocities
!  nicil_get_vion                 | same (no v_rms/drift warnings)     | nicil_ion_velocity
!  nicil_translate_error          | same (prints to iprintw)           | nicil_error_string
!  unit_eta (public)              | unit_eta (protected)               | -
!  -                              | nicil_finalise, nicil_last_error   | nicil_free,
!                                 |                                    |  nicil_last_error_copy
!
! Units, as NICIL: rho [umass/udist^3], Bfield [code, B_G = Bfield*unit_Bfield], T [K],
! eta [udist^2/utime]; dt, du/dt, drifts in code units (they are unit-consistent formulas).
! Differences from NICIL, all deliberate:
!  * n_nden/n_data_out/na are known only after nicil_initialise: allocate state arrays then.
!  * nden_save (the per-point state) is an opaque array in cgs number densities (NICIL keeps it in
!    code units); all zeros is a cold start, as in NICIL.  data_out is in cgs (NICIL: code units).
!  * A rejected input (rho <= 0, T < 0, NaN, ...) or a wrong state size returns eta = 0, increments
!    ierrlist(ierr_input) and sets the optional ierr; nicil_last_error() gives the message.
!  * B = 0 keeps eta_OR (the B -> 0 limit) and the state; NICIL returns eta = 0 and resets the state.
!  * The procedures are not `pure` (they call C).
!  * Real arguments are real(c_double): compile the host with double precision, as NICIL requires.
!  * Thread safety: the module holds one handle; nicil_update_nimhd and the helpers may be called from
!    OpenMP threads at once (each thread its own nden column); nicil_initialise/finalise may not.
!----------------------------------------------------------------------!
module nicil
 use, intrinsic :: iso_c_binding, only: c_int, c_double, c_size_t, c_int64_t, c_ptr, c_null_ptr, &
                                        c_char, c_null_char, c_associated
 implicit none
 private

 !--NICIL's warning/error indices into ierrlist (fatal: incremented; warnings: decremented)
 integer, public, parameter :: ierr_neTconv = 1, ierr_neTle0 = 2, ierr_fdg_in = 3
 integer, public, parameter :: ierr_nRconv = 4, ierr_highfdg = 5, ierr_alion = 6, ierr_T = 7, ierr_B = 8
 integer, public, parameter :: ierr_sigH = 9, ierr_scN = 10, ierr_scI = 11, ierr_drift = 12, ierr_vrms = 13
 integer, public, parameter :: ierr_or = 14, ierr_he = 15, ierr_ad = 16
 integer, public, parameter :: ierr_input = 17   ! not in NICIL: an input the library rejected (fatal)
 integer, public, parameter :: n_fatal = 3, n_warn = 17

 !--C status codes (nicil.h)
 integer, public, parameter :: NICIL_OK = 0, NICIL_ERR_INVALID_INPUT = 5, NICIL_ERR_STATE_SIZE = 6
 integer, public, parameter :: NICIL_ERR_THERMAL = 9

 !--Set by nicil_initialise
 integer,        public, protected :: na = 0, n_nden = 0, n_data_out = 0
 real(c_double), public, protected :: unit_eta = 1.0d0, unit_density = 1.0d0, unit_Bfield_G = 1.0d0

 public :: nicil_initialise, nicil_finalise, nicil_update_nimhd, nicil_translate_error
 public :: nicil_get_dt_nimhd, nicil_get_dudt_nimhd, nicil_get_halldrift, nicil_get_ambidrift
 public :: nicil_get_vion, nicil_last_error

 type, bind(C) :: c_eta
    real(c_double) :: ohm, hall, ambi
 end type c_eta
 type, bind(C) :: c_timesteps
    real(c_double) :: ohm, hall, ambi
 end type c_timesteps
 type, bind(C) :: c_diagnostics
    integer(c_int64_t) :: network_not_converged, dust_fraction_too_high, fully_ionised, zero_temperature
    integer(c_int64_t) :: zero_field, sigma_hall_zeroed, strong_coupling_neutral, strong_coupling_ion
    integer(c_int64_t) :: eta_ohm_large, eta_hall_large, eta_ambi_large, network_iterations
    integer(c_int64_t) :: fallback_guesses, calls
 end type c_diagnostics
 type, bind(C) :: c_output
    type(c_eta)    :: eta
    real(c_double) :: sigma_o, sigma_h, sigma_p, rho_n, n_gas, n_h2, n_h, n_e, n_e_thermal, n_e_cr
    real(c_double) :: ions(13)
    real(c_double) :: zbar, zeta, mu_n, kappa_hall
    integer(c_int) :: itry, converged, fully_ionised
    type(c_diagnostics) :: diag
 end type c_output
 type, bind(C) :: c_ionisation
    real(c_double) :: n_e, n_e_thermal, n_e_cr, zeta
    integer(c_int) :: itry, converged
    type(c_diagnostics) :: diag
 end type c_ionisation

 type(c_ptr), save :: handle = c_null_ptr
 integer,     save :: iprintw = 6

 interface
    integer(c_int) function c_new_default(out) bind(C, name='nicil_new_default')
       import :: c_int, c_ptr
       type(c_ptr), intent(out) :: out
    end function
    integer(c_int) function c_new_from_toml(toml, out) bind(C, name='nicil_new_from_toml')
       import :: c_int, c_ptr, c_char
       character(kind=c_char), intent(in) :: toml(*)
       type(c_ptr), intent(out) :: out
    end function
    integer(c_int) function c_new_from_file(path, out) bind(C, name='nicil_new_from_file')
       import :: c_int, c_ptr, c_char
       character(kind=c_char), intent(in) :: path(*)
       type(c_ptr), intent(out) :: out
    end function
    subroutine c_free(h) bind(C, name='nicil_free')
       import :: c_ptr
       type(c_ptr), value :: h
    end subroutine
    integer(c_size_t) function c_state_size(h) bind(C, name='nicil_state_size')
       import :: c_size_t, c_ptr
       type(c_ptr), value :: h
    end function
    integer(c_size_t) function c_bins(h) bind(C, name='nicil_bins')
       import :: c_size_t, c_ptr
       type(c_ptr), value :: h
    end function
    integer(c_int) function c_suggested_state(h, state, n) bind(C, name='nicil_suggested_state')
       import :: c_int, c_ptr, c_double, c_size_t
       type(c_ptr), value :: h
       real(c_double), intent(inout) :: state(*)
       integer(c_size_t), value :: n
    end function
    integer(c_int) function c_update(h, rho, t, b, state, n, eta, out) bind(C, name='nicil_update')
       import :: c_int, c_ptr, c_double, c_size_t, c_eta, c_output
       type(c_ptr), value :: h
       real(c_double), value :: rho, t, b
       real(c_double), intent(inout) :: state(*)
       integer(c_size_t), value :: n
       type(c_eta), intent(out) :: eta
       type(c_output), intent(out) :: out
    end function
    integer(c_int) function c_update_with_dust(h, rho, t, b, fdg, nf, state, n, eta, out) &
                   bind(C, name='nicil_update_with_dust')
       import :: c_int, c_ptr, c_double, c_size_t, c_eta, c_output
       type(c_ptr), value :: h
       real(c_double), value :: rho, t, b
       real(c_double), intent(in) :: fdg(*)
       integer(c_size_t), value :: nf
       real(c_double), intent(inout) :: state(*)
       integer(c_size_t), value :: n
       type(c_eta), intent(out) :: eta
       type(c_output), intent(out) :: out
    end function
    integer(c_int) function c_update_ionisation(h, rho, t, state, n, out) &
                   bind(C, name='nicil_update_ionisation')
       import :: c_int, c_ptr, c_double, c_size_t, c_ionisation
       type(c_ptr), value :: h
       real(c_double), value :: rho, t
       real(c_double), intent(inout) :: state(*)
       integer(c_size_t), value :: n
       type(c_ionisation), intent(out) :: out
    end function
    integer(c_int) function c_coefficients(h, rho, t, b, state, n, eta, out) bind(C, name='nicil_coefficients')
       import :: c_int, c_ptr, c_double, c_size_t, c_eta, c_output
       type(c_ptr), value :: h
       real(c_double), value :: rho, t, b
       real(c_double), intent(inout) :: state(*)
       integer(c_size_t), value :: n
       type(c_eta), intent(out) :: eta
       type(c_output), intent(out) :: out
    end function
    integer(c_int) function c_grain_densities(h, rho, t, state, n, out, nout) &
                   bind(C, name='nicil_grain_densities')
       import :: c_int, c_ptr, c_double, c_size_t
       type(c_ptr), value :: h
       real(c_double), value :: rho, t
       real(c_double), intent(in) :: state(*)
       integer(c_size_t), value :: n
       real(c_double), intent(out) :: out(*)
       integer(c_size_t), value :: nout
    end function
    integer(c_int) function c_timesteps_f(h, eta, hsml, dt) bind(C, name='nicil_timesteps')
       import :: c_int, c_ptr, c_double, c_eta, c_timesteps
       type(c_ptr), value :: h
       type(c_eta), intent(in) :: eta
       real(c_double), value :: hsml
       type(c_timesteps), intent(out) :: dt
    end function
    integer(c_int) function c_heating_rate(eta, j, b, rho, dudt) bind(C, name='nicil_heating_rate')
       import :: c_int, c_double, c_eta
       type(c_eta), intent(in) :: eta
       real(c_double), intent(in) :: j(3), b(3)
       real(c_double), value :: rho
       real(c_double), intent(out) :: dudt
    end function
    integer(c_int) function c_drift_velocities(eta, j, b, vh, va) bind(C, name='nicil_drift_velocities')
       import :: c_int, c_double, c_eta
       type(c_eta), intent(in) :: eta
       real(c_double), intent(in) :: j(3), b(3)
       real(c_double), intent(out) :: vh(3), va(3)
    end function
    integer(c_int) function c_ion_velocity(eta, v, j, b, vi) bind(C, name='nicil_ion_velocity')
       import :: c_int, c_double, c_eta
       type(c_eta), intent(in) :: eta
       real(c_double), intent(in) :: v(3), j(3), b(3)
       real(c_double), intent(out) :: vi(3)
    end function
    integer(c_size_t) function c_last_error_copy(buf, n) bind(C, name='nicil_last_error_copy')
       import :: c_size_t, c_char
       character(kind=c_char), intent(out) :: buf(*)
       integer(c_size_t), value :: n
    end function
 end interface

contains

!----------------------------------------------------------------------!
!+ Creates the library object (NICIL's defaults, or a TOML file/string of NICIL's parameter names),
!  sets the unit conversions and n_nden, n_data_out, na. ierr = 0 on success, else a C status code
!  (the message is printed to iprint and kept in nicil_last_error()). nden_nimhd0 receives NICIL's
!  suggested initial state (rho = 1e-12 g/cm^3, T = 100 K).
!+
!----------------------------------------------------------------------!
subroutine nicil_initialise(utime,udist,umass,unit_Bfield,ierr,iprint_in,iprintw_in,nden_nimhd0, &
                            config_file,config_toml)
 real(c_double),             intent(in)  :: utime,udist,umass,unit_Bfield
 integer,                    intent(out) :: ierr
 integer,          optional, intent(in)  :: iprint_in,iprintw_in
 real(c_double),   optional, intent(out) :: nden_nimhd0(:)
 character(len=*), optional, intent(in)  :: config_file,config_toml
 integer :: iprint

 iprint = 6
 if (present(iprint_in))  iprint  = iprint_in
 iprintw = iprint
 if (present(iprintw_in)) iprintw = iprintw_in
 call nicil_finalise()
 if (present(config_file)) then
    ierr = c_new_from_file(trim(config_file)//c_null_char, handle)
 elseif (present(config_toml)) then
    ierr = c_new_from_toml(config_toml//c_null_char, handle)
 else
    ierr = c_new_default(handle)
 endif
 if (ierr /= 0) then
    write(iprint,'(2a)') 'NICIL: ERROR: nicil_initialise: ',trim(nicil_last_error())
    return
 endif
 if (.not. (utime > 0. .and. udist > 0. .and. umass > 0. .and. unit_Bfield > 0.)) then
    write(iprint,'(a,4es12.4)') 'NICIL: ERROR: nicil_initialise: code units must be > 0: ', &
                                utime,udist,umass,unit_Bfield
    ierr = NICIL_ERR_INVALID_INPUT
    call nicil_finalise()
    return
 endif
 unit_density  = umass/udist**3
 unit_eta      = udist**2/utime
 unit_Bfield_G = unit_Bfield
 n_nden        = int(c_state_size(handle))
 na            = int(c_bins(handle))
 n_data_out    = 22 + 3*na
 if (present(nden_nimhd0)) then
    if (size(nden_nimhd0) /= n_nden) then
       ierr = NICIL_ERR_STATE_SIZE
       write(iprint,'(a,2i6)') 'NICIL: ERROR: nicil_initialise: size(nden_nimhd0) /= n_nden: ', &
                               size(nden_nimhd0),n_nden
       return
    endif
    ierr = c_suggested_state(handle, nden_nimhd0, int(n_nden,c_size_t))
 endif
 if (present(iprint_in)) write(iprint,'(a,i4,a,i4)') 'NICIL (Rust port via nicil-capi): na = ',na, &
                                                   ', n_nden = ',n_nden
end subroutine nicil_initialise

!+ Frees the library object (not in NICIL). Safe to call twice.
subroutine nicil_finalise()
 if (c_associated(handle)) call c_free(handle)
 handle = c_null_ptr
end subroutine nicil_finalise

!+ The calling thread's last error message (blank if none).
function nicil_last_error() result(msg)
 character(len=512) :: msg
 character(kind=c_char) :: buf(512)
 integer(c_size_t) :: n
 integer :: i
 buf = c_null_char
 n = c_last_error_copy(buf, int(size(buf),c_size_t))
 msg = ' '
 do i = 1,size(buf)
    if (buf(i) == c_null_char) exit
    msg(i:i) = buf(i)
 enddo
end function nicil_last_error

!----------------------------------------------------------------------!
!+ NICIL's main call. icall = 0: ionisation and eta; 1: ionisation only (Bfield ignored, eta = 0);
!  2: eta from the stored network state (thermal part re-solved). rho, Bfield in code units, T in K,
!  eta out in code units. nden_save(n_nden) is the caller's per-point state (0 = cold start).
!+
!----------------------------------------------------------------------!
subroutine nicil_update_nimhd(icall,eta_ohm,eta_hall,eta_ambi,Bfield,rho,T,nden_save,ierrlist, &
                              data_out,itry,fdg_in,ierr)
 integer,                  intent(in)    :: icall
 real(c_double),           intent(out)   :: eta_ohm,eta_hall,eta_ambi
 real(c_double),           intent(in)    :: Bfield,rho,T
 real(c_double),           intent(inout) :: nden_save(:)
 integer,                  intent(inout) :: ierrlist(:)
 real(c_double), optional, intent(out)   :: data_out(:)
 integer,        optional, intent(out)   :: itry
 real(c_double), optional, intent(in)    :: fdg_in(:)
 integer,        optional, intent(out)   :: ierr
 type(c_eta)        :: eta
 type(c_output)     :: out
 type(c_ionisation) :: ion
 integer(c_int)     :: rc
 integer            :: j,k
 real(c_double)     :: rho_cgs,B_G,grains(3*max(na,1))

 eta_ohm = 0.; eta_hall = 0.; eta_ambi = 0.
 if (present(data_out)) data_out = 0.
 if (present(itry)) itry = -1
 rho_cgs = rho*unit_density
 B_G     = Bfield*unit_Bfield_G
 out%eta = c_eta(0.,0.,0.)
 select case(icall)
 case(0)
    if (present(fdg_in)) then
       rc = c_update_with_dust(handle, rho_cgs, T, B_G, fdg_in, int(size(fdg_in),c_size_t), nden_save, &
                               int(size(nden_save),c_size_t), eta, out)
    else
       rc = c_update(handle, rho_cgs, T, B_G, nden_save, int(size(nden_save),c_size_t), eta, out)
    endif
 case(1)
    rc = c_update_ionisation(handle, rho_cgs, T, nden_save, int(size(nden_save),c_size_t), ion)
    if (rc == NICIL_OK) then
       out%diag = ion%diag
       out%itry = ion%itry
    endif
 case(2)
    rc = c_coefficients(handle, rho_cgs, T, B_G, nden_save, int(size(nden_save),c_size_t), eta, out)
 case default
    rc = NICIL_ERR_INVALID_INPUT
 end select
 if (present(ierr)) ierr = rc
 if (rc /= NICIL_OK) then
    if (rc == NICIL_ERR_THERMAL) then
       ierrlist(ierr_neTconv) = ierrlist(ierr_neTconv) + 1
    else
       ierrlist(ierr_input) = ierrlist(ierr_input) + 1
    endif
    return
 endif
 if (icall /= 1) then
    eta_ohm  = eta%ohm /unit_eta
    eta_hall = eta%hall/unit_eta
    eta_ambi = eta%ambi/unit_eta
 endif
 if (present(itry)) itry = out%itry
 !--NICIL counts warnings negatively
 ierrlist(ierr_nRconv)  = ierrlist(ierr_nRconv)  - int(out%diag%network_not_converged)
 ierrlist(ierr_highfdg) = ierrlist(ierr_highfdg) - int(out%diag%dust_fraction_too_high)
 ierrlist(ierr_alion)   = ierrlist(ierr_alion)   - int(out%diag%fully_ionised)
 ierrlist(ierr_T)       = ierrlist(ierr_T)       - int(out%diag%zero_temperature)
 ierrlist(ierr_B)       = ierrlist(ierr_B)       - int(out%diag%zero_field)
 ierrlist(ierr_sigH)    = ierrlist(ierr_sigH)    - int(out%diag%sigma_hall_zeroed)
 ierrlist(ierr_scN)     = ierrlist(ierr_scN)     - int(out%diag%strong_coupling_neutral)
 ierrlist(ierr_scI)     = ierrlist(ierr_scI)     - int(out%diag%strong_coupling_ion)
 ierrlist(ierr_or)      = ierrlist(ierr_or)      - int(out%diag%eta_ohm_large)
 ierrlist(ierr_he)      = ierrlist(ierr_he)      - int(out%diag%eta_hall_large)
 ierrlist(ierr_ad)      = ierrlist(ierr_ad)      - int(out%diag%eta_ambi_large)
 !--NICIL's data_out layout (icall = 0 only), in cgs
 if (present(data_out) .and. icall == 0) then
    if (size(data_out) >= 22) then
       data_out(1) = out%sigma_o
       data_out(2) = out%sigma_h
       data_out(3) = out%sigma_p
       data_out(4) = out%rho_n
       data_out(5) = out%n_gas
       data_out(6) = out%n_h2
       data_out(7) = out%n_h
       data_out(8) = out%n_e
       data_out(9:21) = out%ions
       if (na > 0 .and. size(data_out) >= n_data_out) then
          rc = c_grain_densities(handle, rho_cgs, T, nden_save, int(size(nden_save),c_size_t), grains, &
                                 int(size(grains),c_size_t))
          do j = 1,na
             k = 22 + 3*(j-1)
             data_out(k:k+2) = grains(3*j-2:3*j)
          enddo
       endif
       if (size(data_out) >= 22+3*na) data_out(22+3*na) = out%zeta
    endif
 endif
end subroutine nicil_update_nimhd

!+ dt_OR = Cdt_diff h^2/eta_OR, dt_AD = Cdt_diff h^2/eta_AD, dt_HE = |Cdt_hall h^2/eta_HE|; huge() where
!  an eta is 0 or the input is invalid. Code units in and out.
subroutine nicil_get_dt_nimhd(dtohm,dthall,dtambi,h,eta_ohm,eta_hall,eta_ambi)
 real(c_double), intent(in)  :: h,eta_ohm,eta_hall,eta_ambi
 real(c_double), intent(out) :: dtohm,dthall,dtambi
 type(c_timesteps) :: dt
 dtohm = huge(dtohm); dthall = huge(dthall); dtambi = huge(dtambi)
 if (c_timesteps_f(handle, c_eta(eta_ohm,eta_hall,eta_ambi), h, dt) == NICIL_OK) then
    dtohm = dt%ohm; dthall = dt%hall; dtambi = dt%ambi
 endif
end subroutine nicil_get_dt_nimhd

!+ du/dt = [eta_OR J^2 + eta_AD (J^2 - (J.B)^2/B^2)]/rho (0 for invalid input); code units.
subroutine nicil_get_dudt_nimhd(dudtnonideal,eta_ohm,eta_ambi,rho,J,B)
 real(c_double), intent(out) :: dudtnonideal
 real(c_double), intent(in)  :: J(3),B(3)
 real(c_double), intent(in)  :: eta_ohm,eta_ambi,rho
 if (c_heating_rate(c_eta(eta_ohm,0.d0,eta_ambi), J, B, rho, dudtnonideal) /= NICIL_OK) dudtnonideal = 0.
end subroutine nicil_get_dudt_nimhd

!+ Hall drift v_H = -eta_HE J/|B|.
subroutine nicil_get_halldrift(eta_hall,Bx,By,Bz,jcurrent,vdrift)
 real(c_double), intent(in)  :: eta_hall,Bx,By,Bz,jcurrent(3)
 real(c_double), intent(out) :: vdrift(3)
 real(c_double) :: va(3)
 if (c_drift_velocities(c_eta(0.d0,eta_hall,0.d0), jcurrent, [Bx,By,Bz], vdrift, va) /= NICIL_OK) vdrift = 0.
end subroutine nicil_get_halldrift

!+ Ambipolar drift v_A = eta_AD (J x B)/B^2.
subroutine nicil_get_ambidrift(eta_ambi,Bx,By,Bz,jcurrent,vdrift)
 real(c_double), intent(in)  :: eta_ambi,Bx,By,Bz,jcurrent(3)
 real(c_double), intent(out) :: vdrift(3)
 real(c_double) :: vh(3)
 if (c_drift_velocities(c_eta(0.d0,0.d0,eta_ambi), jcurrent, [Bx,By,Bz], vh, vdrift) /= NICIL_OK) vdrift = 0.
end subroutine nicil_get_ambidrift

!+ Ion velocity v_ion = v + v_H + v_A; vdrift_out = v_H + v_A. ierrlist is kept for NICIL's signature
!  (its v_rms/drift warnings are not implemented).
subroutine nicil_get_vion(eta_hall,eta_ambi,vx,vy,vz,Bx,By,Bz,jcurrent,vion,ierrlist,vdrift_out)
 integer,                  intent(inout) :: ierrlist(:)
 real(c_double),           intent(in)    :: eta_hall,eta_ambi,vx,vy,vz,Bx,By,Bz,jcurrent(3)
 real(c_double),           intent(out)   :: vion(3)
 real(c_double), optional, intent(out)   :: vdrift_out(3)
 if (c_ion_velocity(c_eta(0.d0,eta_hall,eta_ambi), [vx,vy,vz], jcurrent, [Bx,By,Bz], vion) /= NICIL_OK) then
    vion = [vx,vy,vz]
    ierrlist(ierr_input) = ierrlist(ierr_input) + 1
 endif
 if (present(vdrift_out)) vdrift_out = vion - [vx,vy,vz]
end subroutine nicil_get_vion

!+ Prints a message for every raised entry of ierrlist (fatal: > 0; warnings: < 0 unless fatal_only),
!  as NICIL does, to the iprintw unit given at initialisation.
subroutine nicil_translate_error(ierrlist,fatal_only,rho,B,T)
 integer,                  intent(in) :: ierrlist(:)
 logical,                  intent(in) :: fatal_only
 real(c_double), optional, intent(in) :: rho,B,T
 character(len=96)  :: msg(n_warn)
 character(len=128) :: where
 integer :: i
 msg(ierr_neTconv) = 'nicil_ionT_get_ne: n_electronT did not converge'
 msg(ierr_neTle0)  = 'nicil_ionT_get_ne: n_electronT < 0'
 msg(ierr_fdg_in)  = 'calling error: use_fdg_in=.true., but fdg_in not passed in'
 msg(ierr_nRconv)  = 'cosmic-ray network did not converge; only thermal ionisation kept'
 msg(ierr_highfdg) = 'grain fraction is too high.  Setting eta = 0'
 msg(ierr_alion)   = 'gas is fully ionised'
 msg(ierr_T)       = 'input error: T == 0.  Verify your code can legitimately input this.'
 msg(ierr_B)       = 'input error: B == 0.  Verify your code can legitimately input this.'
 msg(ierr_sigH)    = 'sigma_Hall == 0 (would otherwise be dominated by round-off errors)'
 msg(ierr_scN)     = 'strong coupling approximation (rho_n~ rho) invalid'
 msg(ierr_scI)     = 'strong coupling approximation (rho_i<<rho) invalid'
 msg(ierr_drift)   = 'drift velocity ~ 0 approximation invalid'
 msg(ierr_vrms)    = 'vrms_min < v < vrms_max is not true'
 msg(ierr_or)      = 'eta_ohm is above the given threshold'
 msg(ierr_he)      = '|eta_hall| is above the given threshold'
 msg(ierr_ad)      = 'eta_ambi is above the given threshold'
 msg(ierr_input)   = 'input rejected: '//trim(nicil_last_error())
 where = ''
 if (present(rho)) write(where,'(a,es10.3)') '; rho = ',rho
 if (present(B))   write(where,'(2a,es10.3)') trim(where),'; B = ',B
 if (present(T))   write(where,'(2a,es10.3)') trim(where),'; T = ',T
 do i = 1,min(size(ierrlist),n_warn)
    if (ierrlist(i) > 0 .and. (i <= n_fatal .or. i == ierr_input)) then
       write(iprintw,'(3a)') 'NICIL: FATAL ERROR: ',trim(msg(i)),trim(where)
    elseif (ierrlist(i) < 0 .and. .not. fatal_only) then
       write(iprintw,'(2a,i8,2a)') 'NICIL: WARNING: ','Repeated ',-ierrlist(i),' times: ',trim(msg(i))
    endif
 enddo
end subroutine nicil_translate_error

end module nicil
