"""Pictures: plan figures and animations, and the figures of experiments."""

from .plans import HARM_CMAP, animate_plan, plan_figure, plot_plan, plot_plans, save_plan_figure, survival_so_far

__all__ = ["plot_plan", "plan_figure", "save_plan_figure", "plot_plans", "animate_plan", "survival_so_far", "HARM_CMAP"]
