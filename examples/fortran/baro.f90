!-----------------------------------------------------------------------
! The baro sweep of ../shared/reference/README.md through the Fortran module (nicil_mod.f90), written
! as CSV. NICIL's calling sequence: nicil_initialise with code units, nicil_update_nimhd(icall=0) with a
! per-point state nden(n_nden), nicil_get_dt_nimhd, nicil_get_dudt_nimhd, ierrlist.
!  1. cgs units (all four code units 1), one cold start per row -> the CSV;
!  2. the same sweep in astrophysical code units (au, M_sun, G = 1; Phantom's unit_Bfield): eta_OR
!     converted back to cgs must agree with step 1 to 1e-10 (rho and B are rounded by the conversion);
!  3. a rejected input (rho = 0) raises ierrlist(ierr_input).
! Build (see README "Linking"):
!   gfortran -O2 -J build nicil-capi/fortran/nicil_mod.f90 examples/fortran/baro.f90 -o baro_f \
!            target/release/libnicil_capi.a -lpthread -ldl -lm
!-----------------------------------------------------------------------
program baro
 use nicil
 implicit none
 integer, parameter :: dp = kind(1.d0), nrow = 221
 real(dp), parameter :: mu0 = 2.38095236_dp, m_p = 1.67262158e-24_dp, pi = 3.141592653589793_dp
 real(dp), parameter :: au = 1.495978707e13_dp, msun = 1.98847e33_dp, gg = 6.67408e-8_dp
 integer  :: i, ierr, ierrlist(n_warn), iu
 real(dp) :: rho(nrow), T(nrow), B(nrow), eta(3,nrow), nd, e_ohm, e_hall, e_ambi, worst
 real(dp) :: utime, unit_B, dtohm, dthall, dtambi, dudt
 real(dp), allocatable :: nden(:), data_out(:)
 character(len=256) :: outfile

 if (command_argument_count() /= 1) stop 'usage: baro_f OUT.csv'
 call get_command_argument(1, outfile)

 !--1. cgs
 call nicil_initialise(1.0_dp, 1.0_dp, 1.0_dp, 1.0_dp, ierr)
 if (ierr /= 0) error stop 'nicil_initialise failed'
 allocate(nden(n_nden), data_out(n_data_out))
 ierrlist = 0
 do i = 1, nrow
    rho(i) = 10.0_dp**(-22.0_dp + 0.1_dp*(i-1))
    nd     = rho(i)/(mu0*m_p)
    T(i)   = 10.0_dp*sqrt(1.0_dp + (nd/1e11_dp)**0.8_dp)*(1.0_dp + nd/1e16_dp)**(-0.3_dp) &
             *(1.0_dp + nd/1e21_dp)**0.56667_dp
    B(i)   = 1.43e-7_dp*sqrt(nd)
    nden   = 0.0_dp                       ! cold start, as the reference tables
    call nicil_update_nimhd(0, eta(1,i), eta(2,i), eta(3,i), B(i), rho(i), T(i), nden, ierrlist, data_out, ierr=ierr)
    if (ierr /= 0) then
       write(*,'(2a)') 'nicil_update_nimhd: ', trim(nicil_last_error())
       error stop 1
    endif
    if (abs(data_out(8)) <= 0.0_dp .or. data_out(22+3*na) <= 0.0_dp) error stop 'data_out not filled'
 enddo
 if (any(ierrlist(1:n_fatal) > 0)) call nicil_translate_error(ierrlist, .false.)
 call nicil_get_dt_nimhd(dtohm, dthall, dtambi, 1.0e14_dp, eta(1,nrow), eta(2,nrow), eta(3,nrow))
 call nicil_get_dudt_nimhd(dudt, eta(1,nrow), eta(3,nrow), rho(nrow), [1.0_dp,0.0_dp,0.0_dp], [0.0_dp,1.0_dp,0.0_dp])
 if (.not. (dtohm > 0.0_dp .and. dtohm < huge(dtohm) .and. dudt > 0.0_dp)) error stop 'timestep/heating helpers'

 open(newunit=iu, file=trim(outfile), status='replace', action='write')
 write(iu,'(a)') 'rho,T,B,eta_ohm,eta_hall,eta_ambi'
 do i = 1, nrow
    write(iu,'(5(es25.17e3,","),es25.17e3)') rho(i), T(i), B(i), eta(:,i)
 enddo
 close(iu)

 !--3. a rejected input is counted, not fatal to the program
 ierrlist = 0
 call nicil_update_nimhd(0, e_ohm, e_hall, e_ambi, 1.0e-3_dp, 0.0_dp, 10.0_dp, nden, ierrlist, ierr=ierr)
 if (ierr /= NICIL_ERR_INVALID_INPUT .or. ierrlist(ierr_input) /= 1 .or. index(nicil_last_error(), 'rho') == 0) &
    error stop 'rho = 0 was not rejected'

 !--2. code units: au, M_sun, G = 1; B in Phantom's units
 utime  = sqrt(au**3/(gg*msun))
 unit_B = sqrt(4.0_dp*pi*msun/au)/utime
 call nicil_initialise(utime, au, msun, unit_B, ierr)
 if (ierr /= 0) error stop 'nicil_initialise (code units) failed'
 worst = 0.0_dp
 do i = 1, nrow
    nden = 0.0_dp
    call nicil_update_nimhd(0, e_ohm, e_hall, e_ambi, B(i)/unit_B, rho(i)/unit_density, T(i), nden, ierrlist)
    worst = max(worst, abs(e_ohm*unit_eta - eta(1,i))/eta(1,i))
 enddo
 write(*,'(a,es10.3)') 'fortran: code units vs cgs, max relative difference in eta_OR: ', worst
 if (worst > 1.0e-10_dp) error stop 'code-unit conversion disagrees with cgs'
 call nicil_finalise()
end program baro
