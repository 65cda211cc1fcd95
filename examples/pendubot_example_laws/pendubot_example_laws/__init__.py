"""Example balance laws for the Pendubot lab, installed as a package of their own."""
